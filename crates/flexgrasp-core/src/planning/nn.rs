//! Configurations stored flat (one `Vec<f64>`, `dof` values each) with nearest-neighbour
//! queries by linear scan: for the few thousand nodes a planner grows in milliseconds a scan of
//! contiguous memory beats a tree's pointer chasing.

/// A set of configurations, indexed in insertion order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Nodes {
    dof: usize,
    data: Vec<f64>,
}

impl Nodes {
    /// An empty set of `dof`-dimensional configurations.
    pub fn new(dof: usize) -> Self {
        Self {
            dof,
            data: Vec::new(),
        }
    }

    /// The number of configurations.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.dof).unwrap_or(0)
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Adds `q` (its first `dof` values) and returns its index.
    pub fn push(&mut self, q: &[f64]) -> usize {
        let index = self.len();
        self.data.extend_from_slice(&q[..self.dof]);
        index
    }

    /// Configuration `i` (panics if out of range, like slice indexing).
    pub fn get(&self, i: usize) -> &[f64] {
        &self.data[i * self.dof..(i + 1) * self.dof]
    }

    /// Squared Euclidean distance from `q` to configuration `i`.
    fn distance_squared(&self, i: usize, q: &[f64]) -> f64 {
        self.get(i)
            .iter()
            .zip(q)
            .map(|(a, b)| (a - b) * (a - b))
            .sum()
    }

    /// The index of the configuration nearest to `q` and its distance, or `None` if empty.
    pub fn nearest(&self, q: &[f64]) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for i in 0..self.len() {
            let d = self.distance_squared(i, q);
            if best.is_none_or(|(_, b)| d < b) {
                best = Some((i, d));
            }
        }
        best.map(|(i, d)| (i, d.sqrt()))
    }

    /// Indices and distances of the configurations within `radius` of `q`, nearest first.
    pub fn within(&self, q: &[f64], radius: f64) -> Vec<(usize, f64)> {
        let r2 = radius * radius;
        let mut out: Vec<(usize, f64)> = (0..self.len())
            .filter_map(|i| {
                let d = self.distance_squared(i, q);
                (d <= r2).then(|| (i, d.sqrt()))
            })
            .collect();
        out.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        out
    }

    /// Indices and distances of the `k` configurations nearest to `q`, nearest first.
    pub fn k_nearest(&self, q: &[f64], k: usize) -> Vec<(usize, f64)> {
        let mut out: Vec<(usize, f64)> = (0..self.len())
            .map(|i| (i, self.distance_squared(i, q)))
            .collect();
        let k = k.min(out.len());
        if k < out.len() {
            out.select_nth_unstable_by(k, |a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            out.truncate(k);
        }
        out.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        out.into_iter().map(|(i, d)| (i, d.sqrt())).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn queries_agree_with_brute_force() {
        let mut nodes = Nodes::new(2);
        for q in [[0.0, 0.0], [1.0, 0.0], [0.0, 2.0], [3.0, 3.0]] {
            nodes.push(&q);
        }
        assert_eq!(nodes.len(), 4);
        let (i, d) = nodes.nearest(&[0.9, 0.2]).expect("not empty");
        assert_eq!(i, 1);
        assert!((d - (0.01f64 + 0.04).sqrt()).abs() < 1e-12);
        let near: Vec<usize> = nodes.within(&[0.0, 0.0], 2.0).iter().map(|p| p.0).collect();
        assert_eq!(near, vec![0, 1, 2]);
        let k: Vec<usize> = nodes
            .k_nearest(&[3.0, 2.0], 2)
            .iter()
            .map(|p| p.0)
            .collect();
        assert_eq!(k, vec![3, 1]);
        assert!(Nodes::new(3).nearest(&[0.0; 3]).is_none());
    }
}
