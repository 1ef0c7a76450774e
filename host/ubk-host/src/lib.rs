//! ubk-host: everything the host does with boards and data, without a UI.
//!
//! Serial links, board identification, clock mapping, the common timeline, calibration and
//! the IK pipeline, recordings and exports. The `ubk` CLI and the tracker are thin over it.
