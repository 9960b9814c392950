//! Eq. (6) support: which row of the user's `H x ≤ θ` became which facet of
//! the polygon [`ConvexPolygon::from_halfplanes_mapped`] builds.
//!
//! $$ j \mapsto k \iff \frac{h\_j}{\\|h\_j\\|\_2} = n\_k
//!    \ \text{ and } \ \frac{\theta\_j}{\\|h\_j\\|\_2} = \theta\_k $$
//!
//! Row `k` of [`ConvexPolygon::halfplanes`] (edge `k`) is the normalised
//! input row [`FacetMap::row_of_facet`]`(k)`, bit for bit; for every other
//! row, [`FacetMap::facet_of_row`] says why it was dropped.
//!
//! [`ConvexPolygon::from_halfplanes_mapped`]: super::ConvexPolygon::from_halfplanes_mapped
//! [`ConvexPolygon::halfplanes`]: super::ConvexPolygon::halfplanes

/// What became of one input row `h_jᵀ x ≤ θ_j` in the polygon.
///
/// # Example
/// ```
/// use ccmpc::geometry::RowFate;
/// assert_eq!(RowFate::Facet(2).facet(), Some(2));
/// assert_eq!(RowFate::Duplicate { of_row: 0, facet: 2 }.facet(), Some(2));
/// assert_eq!(RowFate::Redundant.facet(), None);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RowFate {
    /// The row is facet `k` (edge `k`, row `k` of the H-representation).
    Facet(usize),
    /// Dropped: the row's line meets the polygon along no edge longer than
    /// [`GEOM_MERGE_REL`](crate::prec::GEOM_MERGE_REL) times the scale; so
    /// are repeats of a redundant row, and rows repeating a facet's row only
    /// up to a scale factor and rounding.
    Redundant,
    /// Dropped: after normalisation the row equals (exactly) the earlier row
    /// `of_row`, which keeps the facet.
    Duplicate {
        /// The lowest-index such row, of fate [`RowFate::Facet`]`(facet)`.
        of_row: usize,
        /// The facet this half-plane supports.
        facet: usize,
    },
}

impl RowFate {
    /// The facet this row's half-plane supports: `Some(k)` for `Facet(k)` and
    /// a duplicate of facet `k`, `None` for a redundant row.
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::RowFate;
    /// let fates = [RowFate::Facet(1), RowFate::Redundant, RowFate::Duplicate { of_row: 0, facet: 1 }];
    /// let facets: Vec<Option<usize>> = fates.iter().map(|f| f.facet()).collect();
    /// assert_eq!(facets, vec![Some(1), None, Some(1)]);
    /// ```
    #[must_use]
    pub fn facet(self) -> Option<usize> {
        match self {
            Self::Facet(k) | Self::Duplicate { facet: k, .. } => Some(k),
            Self::Redundant => None,
        }
    }
}

/// The correspondence, both ways, between the input rows of `H x ≤ θ` and
/// the facets of the polygon built from them.
///
/// The maps are inverse on the kept rows:
/// `facet_of_row(row_of_facet(k)) == RowFate::Facet(k)` for every facet `k`;
/// every other row is [`RowFate::Redundant`] or [`RowFate::Duplicate`].
///
/// # Example
/// ```
/// use nalgebra::{DMatrix, DVector};
/// use ccmpc::geometry::{ConvexPolygon, RowFate};
/// // The triangle x ≥ 0, y ≥ 0, x + y ≤ 1, with the last row given twice.
/// let H = DMatrix::from_row_slice(4, 2, &[1., 1., -1., 0., 0., -1., 1., 1.]);
/// let theta = DVector::from_vec(vec![1., 0., 0., 1.]);
/// let (_, map) = ConvexPolygon::from_halfplanes_mapped(&H, &theta).unwrap();
/// assert_eq!((map.n_rows(), map.n_facets()), (4, 3));
/// for k in 0..map.n_facets() {
///     assert_eq!(map.facet_of_row(map.row_of_facet(k)), RowFate::Facet(k));
/// }
/// assert!(matches!(map.facet_of_row(3), RowFate::Duplicate { of_row: 0, .. }));
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FacetMap {
    fates: Vec<RowFate>,
    facet_rows: Vec<usize>,
}

impl FacetMap {
    /// The map for rows whose first exact copy is `first_copy[j]` and facets
    /// of rows `facet_rows` (distinct first copies).
    pub(crate) fn new(first_copy: &[usize], facet_rows: Vec<usize>) -> Self {
        let mut fates = vec![RowFate::Redundant; first_copy.len()];
        for (k, &j) in facet_rows.iter().enumerate() {
            debug_assert!(first_copy[j] == j && fates[j] == RowFate::Redundant);
            fates[j] = RowFate::Facet(k);
        }
        for (j, &i) in first_copy.iter().enumerate() {
            if i != j {
                if let RowFate::Facet(facet) = fates[i] {
                    fates[j] = RowFate::Duplicate { of_row: i, facet };
                }
            }
        }
        Self { fates, facet_rows }
    }

    /// What became of input row `j`.
    ///
    /// # Panics
    /// If `j ≥ n_rows()`.
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::{ConvexPolygon, RowFate};
    /// use nalgebra::{DMatrix, DVector};
    /// // y ≤ 1 (row 0) is facet 2 of the unit square, counted CCW from the bottom edge.
    /// let H = DMatrix::from_row_slice(5, 2, &[0., 1., 1., 0., 0., -1., -1., 0., 1., 1.]);
    /// let theta = DVector::from_vec(vec![1., 1., 0., 0., 5.]);
    /// let (_, map) = ConvexPolygon::from_halfplanes_mapped(&H, &theta).unwrap();
    /// assert_eq!(map.facet_of_row(0), RowFate::Facet(2));
    /// assert_eq!(map.facet_of_row(4), RowFate::Redundant);
    /// ```
    #[must_use]
    pub fn facet_of_row(&self, j: usize) -> RowFate {
        self.fates[j]
    }

    /// The input row facet `k` (edge `k`) came from.
    ///
    /// # Panics
    /// If `k ≥ n_facets()`.
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::ConvexPolygon;
    /// use nalgebra::{DMatrix, DVector};
    /// let H = DMatrix::from_row_slice(4, 2, &[0., 1., 1., 0., 0., -1., -1., 0.]);
    /// let theta = DVector::from_vec(vec![1., 1., 0., 0.]);
    /// let (_, map) = ConvexPolygon::from_halfplanes_mapped(&H, &theta).unwrap();
    /// // Edge 0 is the bottom, y ≥ 0, given as row 2.
    /// assert_eq!(map.row_of_facet(0), 2);
    /// ```
    #[must_use]
    pub fn row_of_facet(&self, k: usize) -> usize {
        self.facet_rows[k]
    }

    /// Number of input rows (rows of `H`).
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::ConvexPolygon;
    /// use nalgebra::{DMatrix, DVector};
    /// let H = DMatrix::from_row_slice(4, 2, &[-1., 0., 0., -1., 1., 1., 1., 0.]);
    /// let theta = DVector::from_vec(vec![0., 0., 1., 2.]);
    /// let (_, map) = ConvexPolygon::from_halfplanes_mapped(&H, &theta).unwrap();
    /// assert_eq!(map.n_rows(), 4);
    /// ```
    #[must_use]
    pub fn n_rows(&self) -> usize {
        self.fates.len()
    }

    /// Number of facets (edges, rows kept).
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::ConvexPolygon;
    /// use nalgebra::{DMatrix, DVector};
    /// let H = DMatrix::from_row_slice(4, 2, &[-1., 0., 0., -1., 1., 1., 1., 0.]);
    /// let theta = DVector::from_vec(vec![0., 0., 1., 2.]);
    /// let (w, map) = ConvexPolygon::from_halfplanes_mapped(&H, &theta).unwrap();
    /// assert_eq!(map.n_facets(), 3);
    /// assert_eq!(map.n_facets(), w.len());
    /// ```
    #[must_use]
    pub fn n_facets(&self) -> usize {
        self.facet_rows.len()
    }

    /// The fate of every input row, indexed by row.
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::{ConvexPolygon, RowFate};
    /// use nalgebra::{DMatrix, DVector};
    /// let H = DMatrix::from_row_slice(4, 2, &[-1., 0., 0., -1., 1., 1., 1., 0.]);
    /// let theta = DVector::from_vec(vec![0., 0., 1., 7.]);
    /// let (_, map) = ConvexPolygon::from_halfplanes_mapped(&H, &theta).unwrap();
    /// let dropped: Vec<usize> = (0..map.n_rows())
    ///     .filter(|&j| map.fates()[j] == RowFate::Redundant)
    ///     .collect();
    /// assert_eq!(dropped, vec![3]);
    /// ```
    #[must_use]
    pub fn fates(&self) -> &[RowFate] {
        &self.fates
    }

    /// The input row of every facet, indexed by facet.
    ///
    /// # Example
    /// ```
    /// use ccmpc::geometry::ConvexPolygon;
    /// use nalgebra::{DMatrix, DVector};
    /// // x ≥ 0, y ≥ 0, x + y ≤ 1: edges bottom, hypotenuse, left.
    /// let H = DMatrix::from_row_slice(3, 2, &[-1., 0., 0., -1., 1., 1.]);
    /// let theta = DVector::from_vec(vec![0., 0., 1.]);
    /// let (_, map) = ConvexPolygon::from_halfplanes_mapped(&H, &theta).unwrap();
    /// assert_eq!(map.facet_rows(), &[1, 2, 0]);
    /// ```
    #[must_use]
    pub fn facet_rows(&self) -> &[usize] {
        &self.facet_rows
    }
}

#[cfg(test)]
#[path = "facet_map_tests.rs"]
mod tests;
