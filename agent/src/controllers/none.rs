//! `none`: non-reactive, keeps its velocity; attends to nobody.

use super::{ControlLaw, Steer, Tick};

#[derive(Debug, Clone, Copy, Default)]
pub struct NonReactive;

impl ControlLaw for NonReactive {
    fn decide(&mut self, tick: &mut Tick<'_>) -> Steer {
        Steer::new(tick.me.v, tick.me.omega, Vec::new())
    }
}
