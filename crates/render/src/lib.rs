//! The wgpu renderer (planned, issue 8): lit views, debug views and golden images.
//! No code yet.
