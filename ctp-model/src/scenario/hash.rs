//! Content hashes: the scenario's canonical-JSON fingerprint and the
//! project's one SHA-256 helper.

use super::Scenario;

impl Scenario {
    /// Content hash of the scenario: `sha256:` and the hex SHA-256 of its
    /// canonical JSON (the file schema, compact, keys in schema order)
    /// without `description` and `paper`, which do not change the mission.
    /// Formatting, key order, a byte-order mark or comments in `paper` do
    /// not change it; any mission number does. Solution files written by
    /// ctp store it as `scenario_sha256`, and `ctp check` compares it.
    pub fn content_hash(&self) -> String {
        let mut s = self.clone();
        s.description = None;
        s.paper = None;
        // non-finite numbers cannot be serialised; hash their debug form
        let text = serde_json::to_string(&s).unwrap_or_else(|_| format!("{s:?}"));
        fingerprint(text.as_bytes())
    }
}

/// The project's one fingerprint of bytes: `sha256:` and the hex SHA-256
/// of `data` (scenario content hashes, solution files' parents, suite runs,
/// the single-NLP mode's NLP).
pub fn fingerprint(data: &[u8]) -> String {
    format!("sha256:{}", sha256_hex(data))
}

/// SHA-256 (FIPS 180-4, the `sha2` crate) of `data` as lowercase hex.
pub fn sha256_hex(data: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[cfg(test)]
mod hash_tests {
    use super::sha256_hex;

    #[test]
    fn sha256_test_vectors() {
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(
            sha256_hex(b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"
        );
    }
}
