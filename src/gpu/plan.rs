//! Lifetime-based assignment of intermediate tensors to a small set of reusable allocations.
//!
//! Pure bookkeeping, independent of wgpu, so it is unit-tested on its own.

/// One intermediate: its size and the first and last step (dispatch index) that touch it.
#[derive(Clone, Copy, Debug)]
pub struct Lifetime {
    /// Bytes needed (0: nothing uses it, it gets no allocation).
    pub bytes: u64,
    /// First dispatch that uses it (-1: uploaded before the first dispatch).
    pub first: i64,
    /// Last dispatch that uses it (`i64::MAX`: read back after the last dispatch).
    pub last: i64,
}

/// The assignment: which slot each intermediate lives in, and each slot's size.
#[derive(Clone, Debug, Default)]
pub struct Assignment {
    /// `slot_of[i]` is the allocation holding intermediate `i` (`usize::MAX` for one of 0 bytes).
    pub slot_of: Vec<usize>,
    /// Size of each allocation (the largest occupant).
    pub slot_bytes: Vec<u64>,
}

impl Assignment {
    /// Peak bytes of intermediates: every slot is allocated for the whole pass.
    pub fn peak_bytes(&self) -> u64 {
        self.slot_bytes.iter().sum()
    }
}

/// Greedy interval assignment in order of first use: a tensor takes the smallest free slot that
/// already fits, else grows the largest free slot, else opens a new one. Two tensors share a slot
/// only if their lifetimes do not overlap.
pub fn assign(lifetimes: &[Lifetime]) -> Assignment {
    let mut order: Vec<usize> = (0..lifetimes.len()).collect();
    order.sort_by_key(|&i| (lifetimes[i].first, i));
    let mut slot_of = vec![usize::MAX; lifetimes.len()];
    let mut slot_bytes: Vec<u64> = Vec::new();
    let mut busy_until: Vec<i64> = Vec::new(); // last step of the slot's current occupant
    for &i in &order {
        let lt = lifetimes[i];
        if lt.bytes == 0 {
            continue;
        }
        let free: Vec<usize> = (0..slot_bytes.len()).filter(|&s| busy_until[s] < lt.first).collect();
        let fit = free.iter().copied().filter(|&s| slot_bytes[s] >= lt.bytes).min_by_key(|&s| slot_bytes[s]);
        let slot = match fit.or_else(|| free.iter().copied().max_by_key(|&s| slot_bytes[s])) {
            Some(s) => s,
            None => {
                slot_bytes.push(0);
                busy_until.push(i64::MIN);
                slot_bytes.len() - 1
            }
        };
        slot_bytes[slot] = slot_bytes[slot].max(lt.bytes);
        busy_until[slot] = lt.last;
        slot_of[i] = slot;
    }
    Assignment { slot_of, slot_bytes }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_reuses_two_slots() {
        // a -> b -> c -> d: each lives from its producer to its consumer.
        let lts: Vec<Lifetime> = (0..4).map(|i| Lifetime { bytes: 100, first: i, last: i + 1 }).collect();
        let a = assign(&lts);
        assert_eq!(a.slot_bytes.len(), 2);
        assert_eq!(a.peak_bytes(), 200);
        for i in 0..3 {
            assert_ne!(a.slot_of[i], a.slot_of[i + 1]);
        }
    }

    #[test]
    fn unused_intermediates_take_no_slot() {
        // What the input-texture rewrite leaves behind: temps no dispatch binds any more.
        let mut lts: Vec<Lifetime> = (0..5).map(|_| Lifetime { bytes: 0, first: 0, last: 0 }).collect();
        lts.push(Lifetime { bytes: 64, first: 0, last: 3 });
        let a = assign(&lts);
        assert_eq!(a.slot_bytes, vec![64]);
        assert!(a.slot_of[..5].iter().all(|&s| s == usize::MAX));
        assert_eq!(a.slot_of[5], 0);
    }

    #[test]
    fn overlapping_never_share() {
        let mut rng = crate::Rng::new(7);
        let lts: Vec<Lifetime> = (0..200)
            .map(|_| {
                let f = rng.below(50) as i64;
                Lifetime { bytes: 1 + rng.below(1000) as u64, first: f, last: f + rng.below(10) as i64 }
            })
            .collect();
        let a = assign(&lts);
        for i in 0..lts.len() {
            assert!(a.slot_bytes[a.slot_of[i]] >= lts[i].bytes);
            for j in 0..i {
                if a.slot_of[i] == a.slot_of[j] {
                    let disjoint = lts[i].last < lts[j].first || lts[j].last < lts[i].first;
                    assert!(disjoint, "{i} and {j} overlap but share slot {}", a.slot_of[i]);
                }
            }
        }
        assert!(a.peak_bytes() < lts.iter().map(|l| l.bytes).sum::<u64>());
    }
}
