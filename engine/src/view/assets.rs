//! The view's files, embedded in the binary: no network at run time.
//!
//! three.js 0.169.0 from the npm registry (`build/three.module.min.js`,
//! `examples/jsm/controls/OrbitControls.js`, MIT licence in
//! `LICENSE-three.txt`); `view.js` is the project's own scene code, shared
//! by the live page (`index.html`) and the report's replay.

/// The live page.
pub const PAGE: &[u8] = include_bytes!("assets/index.html");
/// The scene: builds the meshes, applies a frame (the project's code).
pub const VIEW_JS: &[u8] = include_bytes!("assets/view.js");
/// three.js, minified ES module.
pub const THREE_JS: &[u8] = include_bytes!("assets/three.module.min.js");
/// three.js's orbit controls (imports `three`).
pub const ORBIT_JS: &[u8] = include_bytes!("assets/OrbitControls.js");
/// three.js's MIT licence.
pub const THREE_LICENSE: &[u8] = include_bytes!("assets/LICENSE-three.txt");

/// `bytes` deflated (zlib, best compression) and base64-encoded: what
/// [`UNPACK`] turns back into the bytes in the page.
pub fn deflated_base64(bytes: &[u8]) -> String {
    use base64::Engine as _;
    use std::io::Write as _;
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    // writing into a Vec cannot fail
    let _ = z.write_all(bytes);
    let packed = z.finish().unwrap_or_default();
    base64::engine::general_purpose::STANDARD.encode(packed)
}

/// A classic script defining `mpUnpack(base64)`, a promise of the text that
/// [`deflated_base64`] packed (the browser's `DecompressionStream`).
pub const UNPACK: &str = "<script>\n\
    window.mpUnpack = (b64) => new Response(new Blob([Uint8Array.from(atob(b64), (c) => c.charCodeAt(0))])\n\
      .stream().pipeThrough(new DecompressionStream('deflate'))).text();\n\
    </script>\n";

/// Scripts that make `three`, its orbit controls and `view.js` importable
/// in a page that has no server (the report): the three files deflated
/// ([`deflated_base64`], 0.69 MB of JavaScript in 0.23 MB of text), unpacked
/// into `blob:` URLs and mapped by an import map added to the page;
/// `window.mpModules` is a promise that resolves once the map is in, after
/// which a script may `import('mpscript/view.js')`. Only classic scripts
/// run before it: an import map must come before the first module.
///
/// Packed once per process (≈ 40 ms of deflate): a report calls it on a
/// second thread while it reads the log, and finds it ready.
pub fn inline_modules() -> &'static str {
    static PACKED: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    PACKED.get_or_init(pack_modules)
}

fn pack_modules() -> String {
    format!(
        "{UNPACK}<script>\nwindow.mpModules = (async () => {{\n\
         const url = async (b64) => URL.createObjectURL(new Blob([await mpUnpack(b64)], {{ type: 'text/javascript' }}));\n\
         const imports = {{ 'three': await url('{}'),\n\
         'three/addons/OrbitControls.js': await url('{}'),\n\
         'mpscript/view.js': await url('{}') }};\n\
         const map = document.createElement('script');\n\
         map.type = 'importmap';\n\
         map.textContent = JSON.stringify({{ imports }});\n\
         document.head.appendChild(map);\n\
         }})();\n</script>\n",
        deflated_base64(THREE_JS),
        deflated_base64(ORBIT_JS),
        deflated_base64(VIEW_JS)
    )
}
