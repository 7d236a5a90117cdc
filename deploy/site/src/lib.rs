//! The robot site: every file a fleet's robots and base station need, rendered from one fleet
//! file (`stmr deploy render`), one installable bundle per machine (`stmr deploy bundle`), and the
//! site's TLS: its CA, one certificate per process, and the router's access control; and the
//! throwaway credentials of a local run that strangers cannot join (`stmr up --secure`).

pub mod bundle;
pub mod local;
pub mod render;
pub mod tls;
pub mod write;
