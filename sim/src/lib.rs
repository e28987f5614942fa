//! drape-sim: the reference cloth simulator that makes the ground truth drape sequences for training.
