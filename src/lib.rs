pub use ctp_autodiff as autodiff;
