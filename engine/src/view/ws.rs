//! The few pieces of RFC 6455 (WebSocket) a read-only stream needs,
//! written out so the view adds no dependency: the handshake's accept key
//! (SHA-1, RFC 3174, then base64), the server's unmasked frames, and a
//! reader of what a page sends (a close, a ping, or anything else, which
//! closes the connection: the stream takes no commands).

use base64::Engine as _;

/// The GUID of RFC 6455 §1.3 appended to the client's key.
const GUID: &str = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";

/// SHA-1 of `data` (RFC 3174). Used only for the handshake's accept key,
/// where the protocol fixes it; it is no security measure.
pub fn sha1(data: &[u8]) -> [u8; 20] {
    let mut h: [u32; 5] = [0x67452301, 0xEFCDAB89, 0x98BADCFE, 0x10325476, 0xC3D2E1F0];
    let mut msg = data.to_vec();
    let bits = (data.len() as u64).wrapping_mul(8);
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&bits.to_be_bytes());
    for block in msg.chunks_exact(64) {
        let mut w = [0u32; 80];
        for i in 0..16 {
            w[i] = u32::from_be_bytes([
                block[4 * i],
                block[4 * i + 1],
                block[4 * i + 2],
                block[4 * i + 3],
            ]);
        }
        for i in 16..80 {
            w[i] = (w[i - 3] ^ w[i - 8] ^ w[i - 14] ^ w[i - 16]).rotate_left(1);
        }
        let [mut a, mut b, mut c, mut d, mut e] = h;
        for (i, wi) in w.iter().enumerate() {
            let (f, k) = match i {
                0..=19 => ((b & c) | (!b & d), 0x5A827999),
                20..=39 => (b ^ c ^ d, 0x6ED9EBA1),
                40..=59 => ((b & c) | (b & d) | (c & d), 0x8F1BBCDC),
                _ => (b ^ c ^ d, 0xCA62C1D6),
            };
            let t = a
                .rotate_left(5)
                .wrapping_add(f)
                .wrapping_add(e)
                .wrapping_add(k)
                .wrapping_add(*wi);
            e = d;
            d = c;
            c = b.rotate_left(30);
            b = a;
            a = t;
        }
        for (x, y) in h.iter_mut().zip([a, b, c, d, e]) {
            *x = x.wrapping_add(y);
        }
    }
    let mut out = [0u8; 20];
    for (i, v) in h.iter().enumerate() {
        out[4 * i..4 * i + 4].copy_from_slice(&v.to_be_bytes());
    }
    out
}

/// `Sec-WebSocket-Accept` for a client's `Sec-WebSocket-Key`.
pub fn accept_key(client_key: &str) -> String {
    let mut s = client_key.trim().to_string();
    s.push_str(GUID);
    base64::engine::general_purpose::STANDARD.encode(sha1(s.as_bytes()))
}

/// Opcodes (RFC 6455 §5.2).
pub const OP_TEXT: u8 = 0x1;
pub const OP_CLOSE: u8 = 0x8;
pub const OP_PING: u8 = 0x9;
pub const OP_PONG: u8 = 0xA;

/// A whole, unmasked server frame (FIN set) around `payload`.
pub fn frame(opcode: u8, payload: &[u8]) -> Vec<u8> {
    let n = payload.len();
    let mut out = Vec::with_capacity(n + 10);
    out.push(0x80 | opcode);
    if n < 126 {
        out.push(n as u8);
    } else if n <= u16::MAX as usize {
        out.push(126);
        out.extend_from_slice(&(n as u16).to_be_bytes());
    } else {
        out.push(127);
        out.extend_from_slice(&(n as u64).to_be_bytes());
    }
    out.extend_from_slice(payload);
    out
}

/// What a page sent, once a whole frame has arrived.
#[derive(Debug, PartialEq, Eq)]
pub enum Incoming {
    /// Not a whole frame yet.
    Partial,
    /// A ping: answer with a pong of this payload. `usize`: bytes consumed.
    Ping(Vec<u8>, usize),
    /// A pong: ignored. `usize`: bytes consumed.
    Pong(usize),
    /// The page closes the connection.
    Close,
    /// Anything else (a data frame, an unmasked frame, a reserved opcode or
    /// bit, a frame over 125 bytes): the view takes no input, so the
    /// connection is closed.
    Refused(&'static str),
}

/// Parse the start of `buf`, the bytes a page has sent.
pub fn parse(buf: &[u8]) -> Incoming {
    if buf.len() < 2 {
        return Incoming::Partial;
    }
    let (b0, b1) = (buf[0], buf[1]);
    if b0 & 0x70 != 0 {
        return Incoming::Refused("reserved bits set");
    }
    if b1 & 0x80 == 0 {
        return Incoming::Refused("unmasked client frame");
    }
    let len = (b1 & 0x7f) as usize;
    if len > 125 {
        return Incoming::Refused("frame too long for a control frame");
    }
    let opcode = b0 & 0x0f;
    match opcode {
        OP_CLOSE => return Incoming::Close,
        OP_PING | OP_PONG => {}
        _ => return Incoming::Refused("the view takes no messages"),
    }
    if b0 & 0x80 == 0 {
        return Incoming::Refused("fragmented control frame");
    }
    let total = 2 + 4 + len;
    if buf.len() < total {
        return Incoming::Partial;
    }
    let mask = [buf[2], buf[3], buf[4], buf[5]];
    let payload: Vec<u8> = buf[6..total]
        .iter()
        .enumerate()
        .map(|(i, b)| b ^ mask[i % 4])
        .collect();
    if opcode == OP_PING {
        Incoming::Ping(payload, total)
    } else {
        Incoming::Pong(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    #[test]
    fn sha1_matches_the_rfc_vectors() {
        assert_eq!(
            hex(&sha1(b"abc")),
            "a9993e364706816aba3e25717850c26c9cd0d89d"
        );
        assert_eq!(
            hex(&sha1(
                b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"
            )),
            "84983e441c3bd26ebaae4aa1f95129e5e54670f1"
        );
        assert_eq!(hex(&sha1(b"")), "da39a3ee5e6b4b0d3255bfef95601890afd80709");
        let million = vec![b'a'; 1_000_000];
        assert_eq!(
            hex(&sha1(&million)),
            "34aa973cd4c4daa4f61eeb2bdbad27316534016f"
        );
    }

    #[test]
    fn accept_key_of_rfc_6455() {
        // RFC 6455 §1.3's example.
        assert_eq!(
            accept_key("dGhlIHNhbXBsZSBub25jZQ=="),
            "s3pPLMBiTxaQ9kYGzzhZRbK+xOo="
        );
    }

    #[test]
    fn frames_carry_their_length() {
        assert_eq!(frame(OP_TEXT, b"hi"), vec![0x81, 2, b'h', b'i']);
        let f = frame(OP_TEXT, &[0; 300]);
        assert_eq!(&f[..4], &[0x81, 126, 1, 44]);
        assert_eq!(f.len(), 304);
        let f = frame(OP_TEXT, &vec![0; 70_000]);
        assert_eq!(f[1], 127);
        assert_eq!(f.len(), 70_010);
    }

    #[test]
    fn a_page_may_ping_and_close_but_not_talk() {
        let ping = [0x89, 0x82, 1, 2, 3, 4, b'o' ^ 1, b'k' ^ 2];
        assert_eq!(parse(&ping), Incoming::Ping(b"ok".to_vec(), 8));
        assert_eq!(parse(&ping[..5]), Incoming::Partial);
        assert_eq!(parse(&[0x88, 0x80, 0, 0, 0, 0]), Incoming::Close);
        assert!(matches!(
            parse(&[0x81, 0x81, 0, 0, 0, 0, b'x']),
            Incoming::Refused(_)
        ));
        assert!(matches!(parse(b"GET / HTTP/1.1"), Incoming::Refused(_)));
        assert!(matches!(parse(&[0x89, 0x05]), Incoming::Refused(_)));
    }
}
