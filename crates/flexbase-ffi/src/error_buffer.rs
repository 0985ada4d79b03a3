//! Error messages for C: a fixed-size per-handle buffer (formatting into it allocates
//! nothing, so a failing step stays allocation-free) and a thread-local one for failed
//! creation.

use std::cell::RefCell;
use std::ffi::c_char;
use std::fmt;

/// Capacity of a message buffer in bytes, including the terminating NUL; longer messages
/// are cut at a character boundary.
pub(crate) const MESSAGE_CAPACITY: usize = 512;

/// A NUL-terminated message in a fixed buffer.
#[derive(Clone)]
pub struct MessageBuffer {
    bytes: [u8; MESSAGE_CAPACITY],
    len: usize,
}

impl Default for MessageBuffer {
    fn default() -> Self {
        Self { bytes: [0; MESSAGE_CAPACITY], len: 0 }
    }
}

impl fmt::Debug for MessageBuffer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl MessageBuffer {
    /// Empties the message.
    pub fn clear(&mut self) {
        self.len = 0;
        self.bytes[0] = 0;
    }

    /// Replaces the message by `args`, formatted without allocation.
    pub fn set(&mut self, args: fmt::Arguments<'_>) {
        self.clear();
        // Truncation is not an error here: `write_str` never fails.
        let _ = fmt::write(self, args);
    }

    /// The message.
    pub fn as_str(&self) -> &str {
        // Only whole characters are ever copied in.
        std::str::from_utf8(&self.bytes[..self.len]).unwrap_or("")
    }

    /// The message as a C string (valid while `self` lives and is not changed).
    pub fn as_ptr(&self) -> *const c_char {
        self.bytes.as_ptr().cast()
    }
}

impl fmt::Write for MessageBuffer {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let room = MESSAGE_CAPACITY - 1 - self.len;
        let mut take = s.len().min(room);
        while !s.is_char_boundary(take) {
            take -= 1;
        }
        self.bytes[self.len..self.len + take].copy_from_slice(&s.as_bytes()[..take]);
        self.len += take;
        self.bytes[self.len] = 0;
        Ok(())
    }
}

thread_local! {
    static THREAD_ERROR: RefCell<MessageBuffer> = RefCell::new(MessageBuffer::default());
}

/// Sets this thread's creation error.
pub fn set_thread_error(message: &str) {
    THREAD_ERROR.with(|e| e.borrow_mut().set(format_args!("{message}")));
}

/// Sets this thread's error from format arguments (no allocation).
pub fn set_thread_error_fmt(args: std::fmt::Arguments<'_>) {
    THREAD_ERROR.with(|e| e.borrow_mut().set(args));
}

/// This thread's creation error as a C string (the thread-local buffer does not move
/// while the thread lives).
pub fn thread_error_ptr() -> *const c_char {
    THREAD_ERROR.with(|e| e.borrow().as_ptr())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A message longer than the buffer is cut at a character boundary and stays
    /// NUL-terminated.
    #[test]
    fn long_messages_are_cut_at_a_character_boundary() {
        let mut b = MessageBuffer::default();
        let long: String = "θ".repeat(MESSAGE_CAPACITY);
        b.set(format_args!("{long}"));
        assert!(b.as_str().len() < MESSAGE_CAPACITY);
        assert!(b.as_str().chars().all(|c| c == 'θ'));
        assert_eq!(b.bytes[b.len], 0);
        b.set(format_args!("short {}", 1));
        assert_eq!(b.as_str(), "short 1");
    }
}
