//! Soak test (issue 6): one simulated hour at 1 kHz (RK4 at 1 ms, the controller at every
//! stage) of `scenarios/soak_paper.toml` or `scenarios/soak_bench_6p7.toml`, a target
//! that never stops moving, and the bounds of `harness.rs` checked on every step:
//! energy-balance residual below 1e-6 J, no allocation after the warm-up (a counting
//! global allocator wraps the system one), finite state and torques, the model's joint
//! limits, no drift. Reports
//! the residual, the largest |τ|, the allocations, peak memory (VmHWM), state bounds and
//! wall time; exits 1 if a bound fails, 2 on bad arguments.
//!
//! ```sh
//! cargo run --release -p flexbase --example soak -- [--model paper|bench_6p7] [--duration 3600] [--rate 1000]
//! ```
//!
//! Not part of `cargo test`; `tests/allocations.rs` runs the same harness for 2 s.

// A `GlobalAlloc` impl is `unsafe` by definition; this one only forwards to `System` and
// bumps a counter. The library itself stays `unsafe`-free.
#![allow(unsafe_code)]

mod harness;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use harness::{SoakConfig, SoakModel, ENERGY_RESIDUAL_BOUND};

/// `System`, counting every allocation and reallocation (all threads).
struct CountingAllocator;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn allocations() -> usize {
    ALLOCATIONS.load(Ordering::Relaxed)
}

fn usage(message: &str) -> ! {
    eprintln!(
        "soak: error: {message}\nusage: soak [--model paper|bench_6p7] [--duration SECONDS] [--rate HZ]"
    );
    std::process::exit(2);
}

fn parse_args() -> SoakConfig {
    let mut config = SoakConfig::default();
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().unwrap_or_else(|| usage(&format!("{flag} needs a value")));
        let number = |flag: &str, v: String| -> f64 {
            match v.parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => x,
                _ => usage(&format!("{flag}: `{v}` is not a finite positive number")),
            }
        };
        match flag.as_str() {
            "--model" => {
                let v = value();
                config.model = SoakModel::from_name(&v)
                    .unwrap_or_else(|| usage(&format!("--model: `{v}` is not paper or bench_6p7")));
            }
            "--duration" => config.duration = number("--duration", value()),
            "--rate" => config.rate = number("--rate", value()),
            "-h" | "--help" => usage("help requested"),
            other => usage(&format!("unknown argument `{other}`")),
        }
    }
    config.warm_up = config.warm_up.min(0.1 * config.duration);
    config
}

fn main() {
    let config = parse_args();
    eprintln!(
        "soak: {} for {} s at {} Hz (RK4, continuous control)",
        config.model.name(),
        config.duration,
        config.rate
    );
    let report = harness::run(&config, allocations, |t, residual| {
        eprintln!("  t = {t:>8.1} s  energy residual max {residual:.3e} J");
    })
    .unwrap_or_else(|e| usage(&e));
    println!("scenario              {}", report.scenario);
    println!("simulated             {} s, {} RK4 steps", report.duration, report.steps);
    println!(
        "energy residual max   {:.3e} J (bound {ENERGY_RESIDUAL_BOUND:e} J)",
        report.energy_residual_max
    );
    println!("largest |tau|         {:.4} N*m", report.tau_max);
    println!("allocations           {} after the warm-up", report.allocations);
    match report.peak_memory_kib {
        Some(k) => println!("peak memory (VmHWM)   {:.1} MiB", k as f64 / 1024.0),
        None => println!("peak memory (VmHWM)   unavailable"),
    }
    println!("largest |q_dot|       {:.4e}", report.q_dot_max);
    println!(
        "peak ||x_b||_K        {:.6e} sqrt(J) (second tenth), {:.6e} sqrt(J) (last tenth){}",
        report.base_peak.0,
        report.base_peak.1,
        if report.drift_checked { "" } else { " (too short for the drift check)" }
    );
    println!(
        "peak |theta_dot|      {:.6e} rad/s (second tenth), {:.6e} rad/s (last tenth)",
        report.speed_peak.0, report.speed_peak.1
    );
    for (i, (lo, hi)) in report.q_range.iter().enumerate() {
        println!("q[{i:>2}] range           [{lo:+.6e}, {hi:+.6e}]");
    }
    match &report.first_limit_violation {
        Some((t, v)) => println!(
            "joint limits          first left at t = {t:.3} s: {}",
            v.describe(&report.joints)
        ),
        None => println!("joint limits          never left"),
    }
    println!(
        "wall time             {:.1} s ({:.1}x real time)",
        report.wall_time,
        report.duration / report.wall_time.max(1e-12)
    );
    if report.failures.is_empty() {
        println!("every bound holds");
    } else {
        for f in &report.failures {
            println!("FAILED: {f}");
        }
        std::process::exit(1);
    }
}
