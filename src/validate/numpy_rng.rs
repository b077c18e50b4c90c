//! NumPy's `default_rng(seed).uniform(low, high, n)`, bit for bit: `SeedSequence` entropy
//! mixing, the PCG64 (XSL-RR 128/64) generator and the 53-bit double conversion.
//!
//! The reference ensembles draw their random action sequences this way; reproducing the stream
//! lets us replay exactly the same actions without storing them.

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;
const PCG_MULT: u128 = (2_549_297_995_355_413_924u128 << 64) | 4_865_540_595_714_422_341u128;

fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut v = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    v = v.wrapping_mul(*hash_const);
    v ^ (v >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let r = MIX_MULT_L
        .wrapping_mul(x)
        .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    r ^ (r >> XSHIFT)
}

/// `SeedSequence(seed).generate_state(n_words, uint32)`.
fn seed_sequence_state(seed: u64, n_words: usize) -> Vec<u32> {
    let entropy: Vec<u32> = if seed >> 32 == 0 {
        vec![seed as u32]
    } else {
        vec![seed as u32, (seed >> 32) as u32]
    };
    let mut pool = [0u32; POOL_SIZE];
    let mut hc = INIT_A;
    for (i, p) in pool.iter_mut().enumerate() {
        *p = hashmix(entropy.get(i).copied().unwrap_or(0), &mut hc);
    }
    for src in 0..POOL_SIZE {
        for dst in 0..POOL_SIZE {
            if src != dst {
                let h = hashmix(pool[src], &mut hc);
                pool[dst] = mix(pool[dst], h);
            }
        }
    }
    for &e in entropy.iter().skip(POOL_SIZE) {
        for p in pool.iter_mut() {
            let h = hashmix(e, &mut hc);
            *p = mix(*p, h);
        }
    }
    let mut hash_const = INIT_B;
    (0..n_words)
        .map(|i| {
            let mut v = pool[i % POOL_SIZE] ^ hash_const;
            hash_const = hash_const.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hash_const);
            v ^ (v >> XSHIFT)
        })
        .collect()
}

/// `numpy.random.default_rng(seed)`: a PCG64 generator.
#[derive(Debug, Clone)]
pub struct NumpyRng {
    state: u128,
    inc: u128,
}

impl NumpyRng {
    /// Seeded as NumPy seeds it (`SeedSequence(seed)` → PCG64 state and increment).
    pub fn new(seed: u64) -> Self {
        let w = seed_sequence_state(seed, 8);
        let word = |i: usize| (w[2 * i] as u64) | ((w[2 * i + 1] as u64) << 32);
        let initstate = ((word(0) as u128) << 64) | word(1) as u128;
        let initseq = ((word(2) as u128) << 64) | word(3) as u128;
        let mut rng = Self {
            state: 0,
            inc: (initseq << 1) | 1,
        };
        rng.step();
        rng.state = rng.state.wrapping_add(initstate);
        rng.step();
        rng
    }

    fn step(&mut self) {
        self.state = self.state.wrapping_mul(PCG_MULT).wrapping_add(self.inc);
    }

    /// The next raw 64-bit output (PCG64's XSL-RR output function).
    pub fn next_u64(&mut self) -> u64 {
        self.step();
        let s = self.state;
        let rot = (s >> 122) as u32;
        (((s >> 64) as u64) ^ (s as u64)).rotate_right(rot)
    }

    /// A double in [0, 1) from the top 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// `uniform(low, high)`.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next_f64()
    }

    /// `uniform(low, high, (rows, cols))`, row-major.
    pub fn uniform_matrix(
        &mut self,
        low: f64,
        high: f64,
        rows: usize,
        cols: usize,
    ) -> Vec<Vec<f64>> {
        (0..rows)
            .map(|_| (0..cols).map(|_| self.uniform(low, high)).collect())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values printed by NumPy 2.1.3: `np.random.default_rng(s).uniform(-1, 1, (2, 3)).tolist()`.
    #[test]
    fn matches_numpy_default_rng() {
        let want100 = [
            [0.6699632610040178, 0.19310805393577457, -0.4222735166175928],
            [-0.9140968586115772, 0.9473087902124284, 0.19294340812937683],
        ];
        let want0 = [
            [0.2739233746429086, -0.4604265724722594, -0.9180529521276106],
            [-0.9669447289429418, 0.6265404784005448, 0.8255111545554434],
        ];
        for (seed, want) in [(100u64, want100), (0, want0)] {
            let got = NumpyRng::new(seed).uniform_matrix(-1.0, 1.0, 2, 3);
            for r in 0..2 {
                for c in 0..3 {
                    assert_eq!(got[r][c], want[r][c], "seed {seed} [{r}][{c}]");
                }
            }
        }
    }
}
