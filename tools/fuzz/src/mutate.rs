//! Seeded mutation of valid inputs: what a corrupted file, a hostile client or a broken drive
//! sends is usually a valid message with a few bytes wrong, cut short, spliced or repeated.

/// SplitMix64: small, seeded, the same numbers on every machine.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A number in `0..n` (`n` > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// True with probability 1/n.
    pub fn one_in(&mut self, n: usize) -> bool {
        self.below(n) == 0
    }
}

/// Numbers that break parsers: limits, overflows, non-finite values, signs.
const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1e309",
    "-1e309",
    "NaN",
    "inf",
    "-inf",
    "1e-320",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "18446744073709551616",
    "-9223372036854775809",
    "340282366920938463463374607431768211456",
    "0.000000000000000000000000000000001",
    "65535",
    "65536",
    "255",
    "256",
    "1.7976931348623157e308",
];

/// One mutated copy of `base`: 1 to 4 edits (sometimes up to 16), each a bit flip, a byte set,
/// inserted or deleted bytes, a duplicated range, a dictionary token, a cut, a splice from
/// another corpus entry, a number swapped for a hostile one or a token repeated many times (deep
/// nesting).
pub fn mutate(rng: &mut Rng, base: &[u8], corpus: &[Vec<u8>], dictionary: &[Vec<u8>]) -> Vec<u8> {
    let mut v = base.to_vec();
    let edits = if rng.one_in(8) {
        1 + rng.below(16)
    } else {
        1 + rng.below(4)
    };
    for _ in 0..edits {
        let len = v.len();
        let at = |rng: &mut Rng| if len == 0 { 0 } else { rng.below(len + 1) };
        match rng.below(11) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.next_u64() as u8;
            }
            2 => {
                let i = at(rng);
                let n = 1 + rng.below(8);
                let bytes: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                v.splice(i..i, bytes);
            }
            3 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below((len - i).min(64));
                v.drain(i..i + n);
            }
            4 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below((len - i).min(256));
                let piece = v[i..i + n].to_vec();
                let j = at(rng);
                v.splice(j..j, piece);
            }
            5 if !dictionary.is_empty() => {
                let token = dictionary[rng.below(dictionary.len())].clone();
                let i = at(rng);
                v.splice(i..i, token);
            }
            6 if len > 0 => v.truncate(rng.below(len)),
            7 if !corpus.is_empty() => {
                let other = &corpus[rng.below(corpus.len())];
                if !other.is_empty() {
                    let i = rng.below(other.len());
                    let n = 1 + rng.below((other.len() - i).min(512));
                    let j = at(rng);
                    let k = (j + rng.below(64)).min(v.len());
                    v.splice(j..k, other[i..i + n].iter().copied());
                }
            }
            8 => {
                // A run of digits (or the end) becomes a hostile number.
                let digits: Vec<usize> = v
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| b.is_ascii_digit())
                    .map(|(i, _)| i)
                    .collect();
                let i = if digits.is_empty() {
                    len
                } else {
                    digits[rng.below(digits.len())]
                };
                let mut j = i;
                while j < v.len() && (v[j].is_ascii_digit() || v[j] == b'.') {
                    j += 1;
                }
                let n = NUMBERS[rng.below(NUMBERS.len())].as_bytes().to_vec();
                v.splice(i..j, n);
            }
            9 if !dictionary.is_empty() => {
                // Depth: one token many times.
                let token = &dictionary[rng.below(dictionary.len())];
                let times = 16 << rng.below(8);
                let i = at(rng);
                let run: Vec<u8> = token.iter().copied().cycle().take(token.len() * times).collect();
                v.splice(i..i, run);
            }
            _ if len > 0 => {
                let i = rng.below(len);
                v[i] = b" \n\t\"\\(){}[],:;0-.e#/"[rng.below(20)];
            }
            _ => v.push(rng.next_u64() as u8),
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_inputs() {
        let base = b"Scene(name: \"x\", run: Run(dt: 0.001))".to_vec();
        let dict = vec![b"(".to_vec(), b"[".to_vec()];
        let run = |seed| {
            let mut rng = Rng::new(seed);
            (0..100)
                .map(|_| mutate(&mut rng, &base, std::slice::from_ref(&base), &dict))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn mutations_change_the_input_and_reach_every_kind() {
        let base = b"{\"op\": \"subscribe\", \"id\": 12}".to_vec();
        let dict = vec![b"{".to_vec()];
        let mut rng = Rng::new(1);
        let outs: Vec<_> = (0..2000).map(|_| mutate(&mut rng, &base, &[], &dict)).collect();
        let changed = outs.iter().filter(|o| **o != base).count();
        assert!(changed > 1900, "{changed} of 2000 changed");
        assert!(outs.iter().any(|o| o.len() < base.len() / 2), "cuts");
        assert!(outs.iter().any(|o| o.len() > 16 * base.len()), "deep repeats");
        assert!(
            outs.iter().any(|o| o.windows(4).any(|w| w == b"1e30")),
            "hostile numbers"
        );
    }

    #[test]
    fn below_stays_in_range() {
        let mut rng = Rng::new(3);
        for n in 1..50 {
            for _ in 0..100 {
                assert!(rng.below(n) < n);
            }
        }
    }
}
