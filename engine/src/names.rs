//! Id → name tables shared between threads: labels and script locations.
//!
//! The script thread interns a name and puts the small id into each
//! [`Setpoint`](crate::stream::Setpoint); the logger and the summaries turn
//! ids back into names. Never touched by the real-time thread.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// An id → name table (labels, script locations); id 0 is "none".
#[derive(Debug, Clone)]
pub struct NameTable {
    names: Vec<String>,
    index: HashMap<String, u32>,
}

impl Default for NameTable {
    fn default() -> Self {
        NameTable {
            names: vec![String::new()],
            index: HashMap::new(),
        }
    }
}

impl NameTable {
    /// The id of `name`, adding it if new.
    pub fn intern(&mut self, name: &str) -> u32 {
        if let Some(&i) = self.index.get(name) {
            return i;
        }
        let i = self.names.len() as u32;
        self.names.push(name.to_string());
        self.index.insert(name.to_string(), i);
        i
    }
    /// The name of an id ("" for 0 or an unknown id).
    pub fn name(&self, id: u32) -> &str {
        self.names
            .get(id as usize)
            .map(String::as_str)
            .unwrap_or("")
    }
    /// Every name, by id (index 0 is "").
    pub fn names(&self) -> &[String] {
        &self.names
    }
}

/// A table shared between the script thread and the log writer.
pub type SharedTable = Arc<Mutex<NameTable>>;
