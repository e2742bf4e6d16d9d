//! Surface extraction: Delaunay tetrahedralization of the fused samples, (later) visibility
//! graph cut, extraction and cleaning.

pub mod delaunay;
pub mod maxflow;
