//! The node processes of convoy, as a library that both binaries link: the
//! `convoy` CLI (`convoy plant`, `convoy leader`, `convoy follower`, and the
//! launcher, recorder, player and bench, which start nodes of their own) and
//! `convoy-node`, the nodes alone. See ARCHITECTURE.md.

pub mod nodes;
