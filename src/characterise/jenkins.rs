//! Jenkins' one-at-a-time hash: the key of a discretised canonical state vector in the
//! state counts, and of the dead state.

/// Jenkins' one-at-a-time hash of `bytes` (u32, wrapping arithmetic, start 0).
pub fn jenkins_one_at_a_time(bytes: &[u8]) -> u32 {
    let mut h = 0u32;
    for &b in bytes {
        h = jenkins_mix(h, b as u32);
    }
    jenkins_finish(h)
}

#[inline(always)]
pub(super) fn jenkins_mix(h: u32, b: u32) -> u32 {
    let h = h.wrapping_add(b);
    let h = h.wrapping_add(h << 10);
    h ^ (h >> 6)
}

#[inline(always)]
pub(super) fn jenkins_finish(h: u32) -> u32 {
    let h = h.wrapping_add(h << 3);
    let h = h ^ (h >> 11);
    h.wrapping_add(h << 15)
}

/// The state of a dead robot: the hash of `len` bytes 0xFF (no live state can produce a
/// 0xFF byte, since K ≤ 255 gives levels 0..=254).
pub fn dead_state(len: usize) -> u32 {
    let mut h = 0u32;
    for _ in 0..len {
        h = jenkins_mix(h, 0xFF);
    }
    jenkins_finish(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jenkins_test_vectors() {
        assert_eq!(jenkins_one_at_a_time(b""), 0);
        assert_eq!(jenkins_one_at_a_time(b"a"), 0xca2e_9442);
        assert_eq!(
            jenkins_one_at_a_time(b"The quick brown fox jumps over the lazy dog"),
            0x519e_91f5
        );
        assert_eq!(dead_state(12), jenkins_one_at_a_time(&[0xFF; 12]));
        assert_eq!(dead_state(17), jenkins_one_at_a_time(&[0xFF; 17]));
    }
}
