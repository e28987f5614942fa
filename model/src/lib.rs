//! drape-model: the generative multi-resolution pyramid cVAE (burn), its losses, training and
//! checkpoints. Generic over the backend; knows nothing of files beyond checkpoints.
