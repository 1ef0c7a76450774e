//! ubk-tracker (being written).
fn main() {}
