//! Registries of live instance and FMU-state pointers (ABI-07). The only global mutable
//! state of the library (THR-01). A pointer that is not registered is never dereferenced.
//! No lock is held while any callback runs (LOG-08): the functions here only touch the sets.

use super::fmustate::FmuState;
use super::instance::Instance;
use std::collections::{BTreeMap, BTreeSet};
use std::ffi::c_void;
use std::sync::{Mutex, MutexGuard, PoisonError};

static INSTANCES: Mutex<BTreeSet<usize>> = Mutex::new(BTreeSet::new());
/// Live FMU state address -> address of the instance that owns it (frees it, SM-03).
static STATES: Mutex<BTreeMap<usize, usize>> = Mutex::new(BTreeMap::new());

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// An emptied B-tree keeps its root node on the heap. Replacing it by a new (unallocated)
/// one leaves nothing allocated once the last instance and state are freed, so a host that
/// then unloads the library (`dlclose`, fmpy after every run) orphans nothing.
fn release_if_empty<C: Default>(c: &mut C, empty: bool) {
    if empty {
        *c = C::default();
    }
}

pub fn add_instance(p: *mut Instance) {
    lock(&INSTANCES).insert(p as usize);
}

/// The instance behind `c` if it is live.
pub fn instance(c: *mut c_void) -> Option<*mut Instance> {
    if c.is_null() {
        return None;
    }
    lock(&INSTANCES)
        .contains(&(c as usize))
        .then_some(c.cast::<Instance>())
}

/// Unregisters `c` and every FMU state it owns; returns them for freeing.
pub fn remove_instance(c: *mut c_void) -> Option<(*mut Instance, Vec<*mut FmuState>)> {
    let addr = c as usize;
    {
        let mut instances = lock(&INSTANCES);
        if !instances.remove(&addr) {
            return None;
        }
        let empty = instances.is_empty();
        release_if_empty(&mut *instances, empty);
    }
    let mut states = lock(&STATES);
    let owned: Vec<usize> = states
        .iter()
        .filter(|(_, owner)| **owner == addr)
        .map(|(s, _)| *s)
        .collect();
    for s in &owned {
        states.remove(s);
    }
    let empty = states.is_empty();
    release_if_empty(&mut *states, empty);
    Some((
        c.cast::<Instance>(),
        owned.into_iter().map(|s| s as *mut FmuState).collect(),
    ))
}

pub fn add_state(s: *mut FmuState, owner: *const Instance) {
    lock(&STATES).insert(s as usize, owner as usize);
}

/// The FMU state behind `s` if it is live.
pub fn state(s: *mut c_void) -> Option<*mut FmuState> {
    if s.is_null() {
        return None;
    }
    lock(&STATES)
        .contains_key(&(s as usize))
        .then_some(s.cast::<FmuState>())
}

/// Unregisters `s`; returns it for freeing if it was live.
pub fn remove_state(s: *mut c_void) -> Option<*mut FmuState> {
    let mut states = lock(&STATES);
    let removed = states.remove(&(s as usize)).map(|_| s.cast::<FmuState>());
    let empty = states.is_empty();
    release_if_empty(&mut *states, empty);
    removed
}

/// Number of live FMU states (for leak tests).
pub fn live_state_count() -> usize {
    lock(&STATES).len()
}

/// Number of live instances (for leak tests).
pub fn live_instance_count() -> usize {
    lock(&INSTANCES).len()
}
