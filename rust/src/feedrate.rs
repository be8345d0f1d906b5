//! (module reserved by the layout of ARCHITECTURE.md; filled by its issue)
