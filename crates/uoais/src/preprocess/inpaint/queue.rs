//! The narrow-band priority queue of OpenCV's fast marching (`CvPriorityQueueFloat`).
//!
//! OpenCV keeps a sorted linked list and inserts a new element after every element whose key is
//! not larger, so among equal arrival times the pixel pushed first pops first. The order decides
//! which neighbours are already known when a pixel is filled, so it must be reproduced exactly:
//! a min-heap on (time, push sequence number) gives the same pop order.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

#[derive(Debug, Clone, Copy)]
struct Entry {
    t: f32,
    seq: u64,
    i: usize,
    j: usize,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    // Reversed so that BinaryHeap (a max-heap) pops the smallest (t, seq). Times are finite
    // (0 or fast-marching distances); -0.0 and 0.0 compare equal as in the C comparison.
    fn cmp(&self, other: &Self) -> Ordering {
        other.t.partial_cmp(&self.t).unwrap_or(Ordering::Equal).then_with(|| other.seq.cmp(&self.seq))
    }
}

/// Min-queue of pixels (row i, column j in the bordered grid) keyed by arrival time.
#[derive(Debug, Default)]
pub(crate) struct FmmQueue {
    heap: BinaryHeap<Entry>,
    next_seq: u64,
}

impl FmmQueue {
    pub(crate) fn new() -> Self {
        FmmQueue::default()
    }

    pub(crate) fn push(&mut self, i: usize, j: usize, t: f32) {
        self.heap.push(Entry { t, seq: self.next_seq, i, j });
        self.next_seq += 1;
    }

    pub(crate) fn pop(&mut self) -> Option<(usize, usize)> {
        self.heap.pop().map(|e| (e.i, e.j))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_times_pop_in_push_order() {
        let mut q = FmmQueue::new();
        q.push(0, 1, 1.0);
        q.push(0, 2, 0.0);
        q.push(0, 3, 1.0);
        q.push(0, 4, 0.5);
        q.push(0, 5, 0.0);
        let order: Vec<usize> = std::iter::from_fn(|| q.pop()).map(|(_, j)| j).collect();
        assert_eq!(order, vec![2, 5, 4, 1, 3]);
    }
}
