//! The trainer's one random stream (data order, augmentation, anchor / ROI sampling).
//!
//! ChaCha8 is portable and its full state is (seed, stream, word position), so a checkpoint can
//! store it in a few bytes and a resumed run continues the exact same stream.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub type TrainRng = ChaCha8Rng;

/// A seeded stream; `stream` separates independent consumers (e.g. one per loader worker).
pub fn seeded(seed: u64, stream: u64) -> TrainRng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// The serialisable position of a [`TrainRng`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    pub seed: [u8; 32],
    pub stream: u64,
    /// Word position as a decimal string (u128 does not fit every JSON reader).
    pub word_pos: String,
}

impl RngState {
    pub fn of(r: &TrainRng) -> Self {
        RngState { seed: r.get_seed(), stream: r.get_stream(), word_pos: r.get_word_pos().to_string() }
    }

    pub fn restore(&self) -> anyhow::Result<TrainRng> {
        let pos: u128 = self
            .word_pos
            .parse()
            .map_err(|e| anyhow::anyhow!("RNG state: word position `{}` is not a number: {e}", self.word_pos))?;
        let mut r = ChaCha8Rng::from_seed(self.seed);
        r.set_stream(self.stream);
        r.set_word_pos(pos);
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn state_round_trip_continues_the_stream() {
        let mut a = seeded(7, 3);
        for _ in 0..13 {
            a.gen::<u32>();
        }
        let s = RngState::of(&a);
        let json = serde_json::to_string(&s).unwrap();
        let mut b = serde_json::from_str::<RngState>(&json).unwrap().restore().unwrap();
        for _ in 0..100 {
            assert_eq!(a.gen::<u64>(), b.gen::<u64>());
        }
    }
}
