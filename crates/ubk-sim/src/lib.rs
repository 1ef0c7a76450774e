//! ubk-sim (being written).
