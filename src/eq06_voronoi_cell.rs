//! Eq. (6): the Voronoi cell of an agent as a polytope `H x ≤ θ`.
