//! drape-body: the body model (SMPL-style), skinning, garments on the body topology, registration,
//! the UV atlas, unposing into canonical space and geometry metrics.
