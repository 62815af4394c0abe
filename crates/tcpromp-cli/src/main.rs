//! `tcpromp`: learn a skill from one demonstration per mode and adapt it under task constraints.
//!
//! This binary only parses arguments, shows progress and reads/writes files; every computation is
//! in the `tcpromp`, `tcpromp-baselines` and `tcpromp-experiments` libraries.
//!
//! Exit codes: 0 success, 1 the task has no solution (the reason is printed), 2 bad input.

// Doc comments here are also the `--help` text, which cites the paper's references as "[22]".
#![allow(rustdoc::broken_intra_doc_links)]

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// `println!` that ends the program quietly when stdout is closed (`tcpromp ... | head`) instead of
/// panicking on the broken pipe.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout().lock(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            eprintln!("error: cannot write to standard output: {e}");
            std::process::exit(2);
        }
    }};
}

mod cmd;

/// What a command ended with, besides an error.
pub enum Outcome {
    /// Done; exit code 0.
    Success,
    /// The task has no solution (the command printed why); exit code 1.
    NoSolution,
}

#[derive(Parser)]
#[command(
    name = "tcpromp",
    version,
    about = "Task-constrained ProMPs: learn a robot skill from one demonstration per mode and adapt it \
             to waypoints, joint ranges, virtual walls and obstacles",
    long_about = None,
    after_help = "Exit codes: 0 success, 1 the task has no solution, 2 bad input.\n\
                  Units: metres, radians, seconds; quaternions are written w,x,y,z."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Algorithm 2: from a scene to a verified joint trajectory (offline plan, online execution).
    Adapt(cmd::adapt::Args),
    /// Forward kinematics: every link frame and the tool point for one joint configuration.
    Fk(cmd::fk::Args),
    /// Inverse kinematics of a tool pose, within the joint limits.
    Ik(cmd::ik::Args),
    /// Trajectory IK: a tool trajectory CSV to a joint trajectory CSV, warm-started step by step.
    IkPath(cmd::ik_path::Args),
    /// Print a scene file resolved into the robot base frame.
    Scene(cmd::scene::Args),
    /// Ground-truth check of a joint trajectory against a scene (exit 0 only when clear).
    Check(cmd::check::Args),
    /// Write a synthetic human demonstration (seeded) for one mode.
    Demo(cmd::demo::Args),
    /// Generalise a demonstration to a new start, end and via-points.
    Generalize(cmd::generalize::Args),
    /// Learn a joint-space ProMP from joint trajectory CSVs.
    Encode(cmd::encode::Args),
    /// List the steps and constraints of a scene that a ProMP violates.
    Constraints(cmd::constraints::Args),
    /// Algorithm 1: optimise a ProMP under the scene's chance constraints.
    Optimize(cmd::optimize::Args),
    /// A ProMP's mean and seeded samples as joint trajectory CSVs (and ROS JointTrajectory JSON).
    Sample(cmd::sample::Args),
    /// Run one of the paper's experiments and write its tables and figures.
    Experiment(cmd::experiment::Args),
}

/// Bad input gets exactly one line: messages of parsers (XML, TOML) may span several, with
/// indented context; their lines are joined with single spaces. Other control characters
/// (a `\r`, `\x0b` or `\x0c` quoted from the input, which a terminal shows as a line break)
/// are written escaped.
fn joined_lines(message: &str) -> String {
    message
        .split('\n')
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
        .chars()
        .flat_map(|c| {
            let escaped: Vec<char> = if c.is_control() {
                c.escape_debug().collect()
            } else {
                vec![c]
            };
            escaped
        })
        .collect()
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(&e),
    };
    let result = match &cli.command {
        Command::Adapt(a) => cmd::adapt::run(a),
        Command::Fk(a) => cmd::fk::run(a),
        Command::Ik(a) => cmd::ik::run(a),
        Command::IkPath(a) => cmd::ik_path::run(a),
        Command::Scene(a) => cmd::scene::run(a),
        Command::Check(a) => cmd::check::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Generalize(a) => cmd::generalize::run(a),
        Command::Encode(a) => cmd::encode::run(a),
        Command::Constraints(a) => cmd::constraints::run(a),
        Command::Optimize(a) => cmd::optimize::run(a),
        Command::Sample(a) => cmd::sample::run(a),
        Command::Experiment(a) => cmd::experiment::run(a),
    };
    match result {
        Ok(Outcome::Success) => ExitCode::SUCCESS,
        Ok(Outcome::NoSolution) => ExitCode::from(1),
        Err(e) if is_no_solution(&e) => {
            eprintln!("{e:#}");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {}", joined_lines(&format!("{e:#}")));
            ExitCode::from(2)
        }
    }
}

/// True when the error is, or wraps, a library `NoSolution` (the task has no solution: exit 1,
/// not bad input). The baselines' and experiments' errors wrap the core's transparently, so they
/// are looked into too (the experiments' keep a core error in `Core` only, also one a baseline
/// raised).
fn is_no_solution(e: &anyhow::Error) -> bool {
    use tcpromp::Error::NoSolution;
    e.chain().any(|c| {
        matches!(c.downcast_ref::<tcpromp::Error>(), Some(NoSolution(_)))
            || matches!(
                c.downcast_ref::<tcpromp_baselines::Error>(),
                Some(tcpromp_baselines::Error::Core(NoSolution(_)))
            )
            || matches!(
                c.downcast_ref::<tcpromp_experiments::Error>(),
                Some(tcpromp_experiments::Error::Core(NoSolution(_)))
            )
    })
}

/// Prints `--help` / `--version` as clap does; any other argument error as one line on stderr
/// with exit code 2: clap's message with what it names (the missing arguments, which clap puts on
/// the lines after its first) and its tip, if any.
fn usage_error(e: &clap::Error) -> ExitCode {
    if !e.use_stderr() {
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    eprintln!("{} (see --help)", one_line(&e.render().to_string()));
    ExitCode::from(2)
}

/// clap's rendered error as one line: everything before its `Usage:` section, joined, with the
/// lines that name arguments separated by commas.
fn one_line(rendered: &str) -> String {
    let mut lines = rendered
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .filter(|l| !l.is_empty());
    let mut text = lines
        .next()
        .unwrap_or("error: invalid arguments")
        .to_string();
    let (tips, named): (Vec<&str>, Vec<&str>) = lines.partition(|l| l.starts_with("tip:"));
    if !named.is_empty() {
        if !text.ends_with(':') {
            text.push(':');
        }
        text.push(' ');
        text.push_str(&named.join(", "));
    }
    for t in tips {
        text.push_str("; ");
        text.push_str(t);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_arguments_are_named_on_one_line() {
        for (args, needles) in [
            (
                &["tcpromp", "fk"][..],
                &["not provided: --q <Q1,...,QN>"][..],
            ),
            (
                &["tcpromp", "check", "--scene", "x"],
                &["--trajectory <TRAJECTORY>"],
            ),
            (&["tcpromp", "experiment"], &["<NAME>"]),
            (
                &["tcpromp", "fk", "--qq", "0"],
                &["'--qq'", "tip:", "'--q'"],
            ),
            (
                &["tcpromp", "encode", "--n-basis", "x"],
                &["'x'", "--n-basis"],
            ),
        ] {
            let e = Cli::try_parse_from(args).err().expect("an argument error");
            let line = one_line(&e.render().to_string());
            assert!(!line.contains('\n'), "{line}");
            for n in needles {
                assert!(line.contains(n), "{args:?}: {line:?} lacks {n:?}");
            }
        }
    }

    #[test]
    fn a_library_no_solution_is_exit_1_through_every_wrapper() {
        let core = || tcpromp::Error::NoSolution("unreachable pose".into());
        assert!(is_no_solution(&anyhow::Error::new(core())));
        assert!(is_no_solution(
            &anyhow::Error::new(core()).context("optimising")
        ));
        assert!(is_no_solution(&anyhow::Error::new(
            tcpromp_baselines::Error::Core(core())
        )));
        assert!(is_no_solution(&anyhow::Error::new(
            tcpromp_experiments::Error::from(tcpromp_baselines::Error::Core(core()))
        )));
        assert!(!is_no_solution(&anyhow::Error::new(
            tcpromp::Error::invalid("x", "bad")
        )));
    }
}
