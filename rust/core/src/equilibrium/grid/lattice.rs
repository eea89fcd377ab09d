//! The multi-index of a regular grid of `g` points on each of `m` axes, in C order (last
//! axis fastest): flat index `p = sum_a i_a stride_a`, `stride_a = g^(m - 1 - a)`. The grid
//! search walks it point by point, reads a point's coordinates and its axis neighbours, and
//! walks its cells (the `(g - 1)^m` boxes of `2^m` corners).

/// The index arithmetic of an `m`-axis grid of `g` points per axis.
#[derive(Debug, Clone)]
pub(crate) struct Lattice {
    g: usize,
    stride: Vec<usize>,
}

impl Lattice {
    pub(crate) fn new(m: usize, g: usize) -> Self {
        let mut stride = vec![1usize; m];
        for a in (0..m.saturating_sub(1)).rev() {
            stride[a] = stride[a + 1] * g;
        }
        Lattice { g, stride }
    }

    /// Points on each axis.
    pub(crate) fn g(&self) -> usize {
        self.g
    }

    /// Number of axes.
    pub(crate) fn m(&self) -> usize {
        self.stride.len()
    }

    /// Number of points, `g^m`.
    pub(crate) fn len(&self) -> usize {
        self.g.pow(self.m() as u32)
    }

    /// Flat-index step along axis `a`.
    pub(crate) fn stride(&self, a: usize) -> usize {
        self.stride[a]
    }

    /// Coordinate of point `p` on axis `a`.
    pub(crate) fn coord(&self, p: usize, a: usize) -> usize {
        (p / self.stride[a]) % self.g
    }

    /// The axis neighbours of point `p` (up to `2m`, fewer on the boundary).
    pub(crate) fn neighbours(&self, p: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.m()).flat_map(move |a| {
            let (i, s) = (self.coord(p, a), self.stride[a]);
            [(i > 0).then(|| p - s), (i + 1 < self.g).then(|| p + s)]
                .into_iter()
                .flatten()
        })
    }

    /// Number of cells, `(g - 1)^m`.
    pub(crate) fn cells(&self) -> usize {
        self.g.saturating_sub(1).pow(self.m() as u32)
    }

    /// Flat index of the lower corner of cell `c` (cells in C order).
    pub(crate) fn cell_base(&self, c: usize) -> usize {
        let mut rest = c;
        let mut base = 0;
        for a in (0..self.m()).rev() {
            base += (rest % (self.g - 1)) * self.stride[a];
            rest /= self.g - 1;
        }
        base
    }

    /// Offsets of a cell's `2^m` corners from its lower corner.
    pub(crate) fn corner_offsets(&self) -> Vec<usize> {
        let m = self.m();
        (0..1usize << m)
            .map(|bits| {
                (0..m)
                    .map(|a| ((bits >> (m - 1 - a)) & 1) * self.stride[a])
                    .sum()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::Lattice;

    #[test]
    fn c_order_coordinates_neighbours_and_cells() {
        let l = Lattice::new(3, 4);
        assert_eq!(l.len(), 64);
        let p = 4 * 4 + 2 * 4 + 3; // (1, 2, 3)
        assert_eq!((l.coord(p, 0), l.coord(p, 1), l.coord(p, 2)), (1, 2, 3));
        let mut nb: Vec<usize> = l.neighbours(p).collect();
        nb.sort();
        assert_eq!(nb, vec![p - 16, p - 4, p - 1, p + 4, p + 16]);
        assert_eq!(l.cells(), 27);
        assert_eq!(l.cell_base(26), 2 * 16 + 2 * 4 + 2);
        assert_eq!(l.corner_offsets(), vec![0, 1, 4, 5, 16, 17, 20, 21]);
        let one = Lattice::new(0, 1); // n = 2: a single point, one cell
        assert_eq!(
            (one.len(), one.cells(), one.corner_offsets()),
            (1, 1, vec![0])
        );
    }
}
