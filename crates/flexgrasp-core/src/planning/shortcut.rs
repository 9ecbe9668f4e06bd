//! Path shortening after a search: drop waypoints whose neighbours see each other, then random
//! shortcuts between two points on the path (Geraerts & Overmars 2007), each kept only if its
//! straight edge is free. Planners' paths zig-zag; this makes them short and direct.

use super::{Space, path_length};
use crate::robot::SplitMix64;

/// `path` shortened: a greedy pass that removes every waypoint whose two neighbours are joined by
/// a free edge, then `attempts` random shortcuts. The ends never move.
pub fn shortcut(
    space: &Space<'_>,
    path: Vec<Vec<f64>>,
    attempts: usize,
    rng: &mut SplitMix64,
) -> Vec<Vec<f64>> {
    let mut path = remove_redundant(space, path);
    for _ in 0..attempts {
        if path.len() < 3 {
            break;
        }
        let total = path_length(&path);
        let (mut s1, mut s2) = (rng.uniform(0.0, total), rng.uniform(0.0, total));
        if s1 > s2 {
            std::mem::swap(&mut s1, &mut s2);
        }
        let (i, qa) = point_at(&path, s1);
        let (j, qb) = point_at(&path, s2);
        if i == j {
            continue; // one segment is straight already
        }
        if !space.is_free(&qa) || !space.is_free(&qb) || !space.edge_free(&qa, &qb) {
            continue;
        }
        // path[..=i], qa, qb, path[j + 1..]
        let mut next = Vec::with_capacity(path.len());
        next.extend(path.drain(..=i));
        let rest: Vec<Vec<f64>> = path.drain(j - i..).collect();
        push_distinct(&mut next, qa);
        push_distinct(&mut next, qb);
        for q in rest {
            push_distinct(&mut next, q);
        }
        path = next;
    }
    remove_redundant(space, path)
}

/// Removes waypoints whose neighbours are joined by a free edge (one pass, left to right).
pub fn remove_redundant(space: &Space<'_>, mut path: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let mut i = 0;
    while i + 2 < path.len() {
        if space.edge_free(&path[i], &path[i + 2]) {
            path.remove(i + 1);
        } else {
            i += 1;
        }
    }
    path
}

/// The segment holding arc length `s` along `path` and the point there.
fn point_at(path: &[Vec<f64>], s: f64) -> (usize, Vec<f64>) {
    let mut left = s;
    for (i, w) in path.windows(2).enumerate() {
        let d = Space::distance(&w[0], &w[1]);
        if left <= d || i + 2 == path.len() {
            let t = if d > 0.0 {
                (left / d).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + t * (b - a))
                .collect();
            return (i, q);
        }
        left -= d;
    }
    (0, path.first().cloned().unwrap_or_default())
}

/// Appends `q` unless it equals the last waypoint.
fn push_distinct(path: &mut Vec<Vec<f64>>, q: Vec<f64>) {
    if path
        .last()
        .is_none_or(|last| Space::distance(last, &q) > 1e-12)
    {
        path.push(q);
    }
}
