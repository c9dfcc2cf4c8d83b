//! The wire contract of the rollo process set: messages, their common
//! header, and service names. (The messages land with the process set; this
//! crate holds only plain data and never depends on the model.)
