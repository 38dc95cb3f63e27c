//! The structured edge forest on the host: the model as plain data ([`model`]), the frame
//! padding shared by training and detection ([`pad`]), and training ([`train`]).

pub mod encode;
pub mod model;
pub mod pad;
pub mod train;
