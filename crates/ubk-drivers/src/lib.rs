//! ubk-drivers (being written).
#![no_std]
