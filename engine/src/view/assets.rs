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

/// An `<script type="importmap">` that resolves `three`, its orbit
/// controls and `view.js` to `data:` URLs: a page that needs no server
/// (the report).
pub fn inline_import_map() -> String {
    use base64::Engine as _;
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    format!(
        "<script type=\"importmap\">{{\"imports\":{{\"three\":\"data:text/javascript;base64,{}\",\
         \"three/addons/OrbitControls.js\":\"data:text/javascript;base64,{}\",\
         \"mpscript/view.js\":\"data:text/javascript;base64,{}\"}}}}</script>",
        b64(THREE_JS),
        b64(ORBIT_JS),
        b64(VIEW_JS)
    )
}
