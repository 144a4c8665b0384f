//! SIGINT/SIGTERM/SIGHUP cleanup of the one output set a process writes at a time: the
//! handler unlinks the files the set may hold (by name, async-signal-safe calls only),
//! the temporary directory and the lock, then dies of the signal with the default
//! action. A signal the process was started ignoring (`nohup`, a background job of a
//! script) stays ignored.

use super::{MARKER, OUTPUT_FILES};
use std::ffi::CString;
use std::path::Path;
use std::sync::atomic::{AtomicI32, AtomicPtr, AtomicU8, Ordering};

/// What the handler removes: files first, then the directory, then the lock.
struct Paths {
    files: Vec<CString>,
    dir: CString,
    lock: CString,
}

static PATHS: AtomicPtr<Paths> = AtomicPtr::new(std::ptr::null_mut());
/// 0: idle, 1: committing (signals wait), 2: the handler is cleaning up.
static STATE: AtomicU8 = AtomicU8::new(0);
static PENDING: AtomicI32 = AtomicI32::new(0);

/// The signals that end a run with its cleanup.
pub(super) const SIGNALS: [libc::c_int; 3] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP];

fn c(p: &Path) -> CString {
    use std::os::unix::ffi::OsStrExt;
    CString::new(p.as_os_str().as_bytes()).unwrap_or_default()
}

pub(super) fn register(tmp: &Path, lock: &Path) {
    let pid = std::process::id();
    let mut files = vec![c(&tmp.join(MARKER))];
    for f in OUTPUT_FILES.iter().chain(&[MARKER]) {
        files.push(c(&tmp.join(f)));
        // write_atomic's and the plots' temporary names.
        files.push(c(&tmp.join(format!(".{f}.tmp{pid}"))));
        if let Some((stem, ext)) = f.rsplit_once('.') {
            files.push(c(&tmp.join(format!(".{stem}.tmp{pid}.{ext}"))));
        }
    }
    let paths = Box::new(Paths {
        files,
        dir: c(tmp),
        lock: c(lock),
    });
    // Leaked on purpose: the handler may read it at any time.
    let old = PATHS.swap(Box::into_raw(paths), Ordering::SeqCst);
    let _ = old; // a previous set's paths stay leaked (a few hundred bytes).
    install();
}

pub(super) fn unregister() {
    PATHS.store(std::ptr::null_mut(), Ordering::SeqCst);
}

fn install() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| unsafe {
        let h = handler as extern "C" fn(libc::c_int) as libc::sighandler_t;
        for sig in SIGNALS {
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(sig, std::ptr::null(), &mut old) == 0
                && old.sa_sigaction == libc::SIG_IGN
            {
                continue;
            }
            libc::signal(sig, h);
        }
    });
}

extern "C" fn handler(sig: libc::c_int) {
    match STATE.compare_exchange(0, 2, Ordering::SeqCst, Ordering::SeqCst) {
        Ok(_) => {
            let p = PATHS.swap(std::ptr::null_mut(), Ordering::SeqCst);
            if !p.is_null() {
                // SAFETY: leaked, never freed; only unlink/rmdir (async-signal-safe).
                let p = unsafe { &*p };
                for f in &p.files {
                    unsafe { libc::unlink(f.as_ptr()) };
                }
                unsafe {
                    libc::rmdir(p.dir.as_ptr());
                    libc::unlink(p.lock.as_ptr());
                }
            }
            die(sig);
        }
        // Committing: die once the swap is done.
        Err(1) => PENDING.store(sig, Ordering::SeqCst),
        // Another thread's handler is already cleaning up.
        Err(_) => {}
    }
}

fn die(sig: libc::c_int) {
    unsafe {
        libc::signal(sig, libc::SIG_DFL);
        libc::raise(sig);
    }
}

/// Whether the commit may go on (false: a handler is cleaning up).
pub(super) fn begin_commit() -> bool {
    STATE
        .compare_exchange(0, 1, Ordering::SeqCst, Ordering::SeqCst)
        .is_ok()
}

pub(super) fn end_commit() {
    unregister();
    STATE.store(0, Ordering::SeqCst);
    let sig = PENDING.swap(0, Ordering::SeqCst);
    if sig != 0 {
        die(sig);
    }
}
