//! The motion value: the [`Motion`] tree (its primitives behind
//! [`Primitive`], its combinators), the chain `then` builds; how long a
//! motion lasts and how it is named in messages.

use super::primitive::{Custom, Hold, Primitive, SineSpec};
use super::{Coords, CustomFn};
use std::sync::Arc;

/// A motion value. Cheap to clone (children are shared).
#[derive(Clone)]
pub enum Motion {
    /// A primitive: a motion with no inner motion ([`super::primitive`]).
    Prim(Arc<dyn Primitive>),
    /// Parts one after another (resolved: joins inserted).
    Seq(Arc<Vec<Motion>>),
    /// Parts one after another as `then` builds them: a persistent list, each
    /// `then` adds one [`Link`] and shares the ones before, so a chain of `n`
    /// parts costs `n` links, not `n²/2` copies. [`Motion::resolve`] turns it
    /// into a [`Motion::Seq`].
    Chain(Arc<Link>),
    /// Superposition of offsets (the shorter part holds its end).
    Sum(Arc<Motion>, Arc<Motion>),
    /// Every coordinate scaled.
    Scale(Arc<Motion>, f64),
    /// The motion `n` times in a row.
    Repeat(Arc<Motion>, u32),
    /// Time scaled: `k` > 1 plays faster.
    Speed(Arc<Motion>, f64),
    /// Played backwards.
    Reverse(Arc<Motion>),
    /// `a`, then a smooth hand-over to `b` during the last `overlap` s of `a`.
    Blend(Arc<Motion>, Arc<Motion>, f64),
    /// Rotations of the motion taken about a point of the platform frame (m).
    About(Arc<Motion>, [f64; 3]),
    /// A label carried into the setpoints.
    Label(Arc<Motion>, u16, Arc<str>),
    /// Offsets from where the motion before it ends: played, it starts at
    /// that pose and moves by the inner motion's coordinates (added
    /// coordinate by coordinate, as `+` does). Unresolved, from home.
    Relative(Arc<Motion>),
}

/// One part of a [`Motion::Chain`] and the chain before it.
pub struct Link {
    pub(super) prev: Option<Arc<Link>>,
    pub(super) part: Motion,
    /// Parts up to and including this one.
    pub(super) len: usize,
    /// Duration of the parts up to and including this one (s).
    pub(super) end: f64,
}

impl Link {
    pub(super) fn push(prev: Option<Arc<Link>>, part: Motion) -> Arc<Link> {
        let (len, end) = prev.as_ref().map_or((0, 0.0), |l| (l.len, l.end));
        let end = end + part.duration();
        Arc::new(Link {
            prev,
            part,
            len: len + 1,
            end,
        })
    }

    /// The part that holds time `t` of the chain ending at this link (the
    /// earliest link whose chain before it ends at or before `t`), its
    /// start and its duration (s).
    ///
    /// # Real-time
    /// A walk back along the links; no allocation.
    pub(super) fn part_at(&self, t: f64) -> (&Motion, f64, f64) {
        let mut link = self;
        while let Some(prev) = link.prev.as_deref() {
            if t >= prev.end {
                break;
            }
            link = prev;
        }
        let start = link.prev.as_ref().map_or(0.0, |p| p.end);
        (&link.part, start, link.part.duration())
    }

    /// The links from the last to the first.
    pub(super) fn iter(&self) -> impl Iterator<Item = &Link> {
        std::iter::successors(Some(self), |l| l.prev.as_deref())
    }

    /// The parts in order.
    pub fn parts(&self) -> Vec<Motion> {
        let mut v: Vec<Motion> = self.iter().map(|l| l.part.clone()).collect();
        v.reverse();
        v
    }

    /// Number of parts.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Never empty (a chain has at least one part).
    pub fn is_empty(&self) -> bool {
        false
    }
}

impl Drop for Link {
    /// Drops a long chain link by link, not recursively (a chain of 10⁶
    /// parts would overflow the stack).
    fn drop(&mut self) {
        let mut prev = self.prev.take();
        while let Some(l) = prev {
            match Arc::try_unwrap(l) {
                Ok(mut link) => prev = link.prev.take(),
                Err(_) => break,
            }
        }
    }
}

impl std::fmt::Debug for Motion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.describe())
    }
}

impl Motion {
    /// A constant offset: added to a motion (`Sum`), it shifts every pose
    /// by `p`.
    pub fn offset(p: Coords) -> Motion {
        Motion::prim(Hold {
            pose: Some(p),
            duration: 0.0,
        })
    }

    /// A sine, pivoted about `spec.pivot` when that is not the origin.
    pub fn sine(spec: SineSpec) -> Motion {
        let pivot = spec.pivot;
        let m = Motion::prim(SineSpec {
            pivot: [0.0; 3],
            ..spec
        });
        if pivot != [0.0; 3] {
            Motion::About(Arc::new(m), pivot)
        } else {
            m
        }
    }

    /// A user closure motion.
    pub fn custom(duration: f64, f: CustomFn) -> Motion {
        Motion::prim(Custom::new(duration, f))
    }

    /// `self` then `other` (flattened into one chain). Costs one link when
    /// `self` is a chain and `other` a single part, so building a chain of
    /// `n` parts one `then` at a time is linear in `n`.
    pub fn then(&self, other: &Motion) -> Motion {
        let mut link = match self {
            Motion::Chain(l) => Some(l.clone()),
            Motion::Seq(p) => p.iter().fold(None, |l, m| Some(Link::push(l, m.clone()))),
            m => Some(Link::push(None, m.clone())),
        };
        match other {
            Motion::Chain(l) => {
                for m in l.parts() {
                    link = Some(Link::push(link, m));
                }
            }
            Motion::Seq(p) => {
                for m in p.iter() {
                    link = Some(Link::push(link, m.clone()));
                }
            }
            m => link = Some(Link::push(link, m.clone())),
        }
        match link {
            Some(l) => Motion::Chain(l),
            None => other.clone(),
        }
    }

    /// Duration (s). For a sequence not yet resolved, joins are not counted.
    pub fn duration(&self) -> f64 {
        match self {
            Motion::Prim(p) => p.duration(),
            Motion::Seq(parts) => parts.iter().map(|m| m.duration()).sum(),
            Motion::Chain(l) => l.end,
            Motion::Sum(a, b) => a.duration().max(b.duration()),
            Motion::Scale(a, _)
            | Motion::Reverse(a)
            | Motion::About(a, _)
            | Motion::Relative(a)
            | Motion::Label(a, ..) => a.duration(),
            Motion::Repeat(a, n) => a.duration() * f64::from(*n),
            Motion::Speed(a, k) => a.duration() / k,
            Motion::Blend(a, b, s) => a.duration() + b.duration() - s,
        }
    }

    /// Short description for messages ("sine(z, 3.000 s)").
    pub fn describe(&self) -> String {
        let d = self.duration();
        let name = match self {
            Motion::Prim(p) => p.name(),
            Motion::Seq(p) => format!("sequence of {}", p.len()),
            Motion::Chain(l) => format!("sequence of {}", l.len),
            Motion::Sum(..) => "sum".into(),
            Motion::Scale(_, k) => format!("scale({k})"),
            Motion::Repeat(_, n) => format!("repeat({n})"),
            Motion::Speed(_, k) => format!("speed({k})"),
            Motion::Reverse(_) => "reverse".into(),
            Motion::Blend(..) => "blend".into(),
            Motion::About(..) => "about".into(),
            Motion::Label(_, _, n) => format!("label(\"{n}\")"),
            Motion::Relative(_) => "relative".into(),
        };
        format!("{name}, {d:.3} s")
    }
}
