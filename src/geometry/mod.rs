//! Planar geometry for the deployment region `W` and the Voronoi cells:
//! convex polygons, half-plane clipping and Chebyshev centres.
//! Owned by the geometry work (issue 3).
