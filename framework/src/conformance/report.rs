//! The result of a conformance run: a list of named checks, each passed or failed with a message
//! that says what was expected.

use std::fmt;

/// One named check.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Check {
    /// A stable snake_case name, e.g. `rows_sum_to_one`.
    pub name: String,
    /// Whether it passed.
    pub passed: bool,
    /// What was checked and, on failure, what was expected and what was found.
    pub message: String,
}

/// The checks run on one subject (a component kind with a sample spec, an environment, ...).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConformanceReport {
    /// What was checked, e.g. `sub_policy kind \`linear_gaussian\``.
    pub subject: String,
    /// The checks in the order they ran.
    pub checks: Vec<Check>,
}

impl ConformanceReport {
    /// An empty report on `subject`.
    pub fn new(subject: impl Into<String>) -> Self {
        ConformanceReport {
            subject: subject.into(),
            checks: Vec::new(),
        }
    }

    /// Records a passed check.
    pub fn pass(&mut self, name: &str, message: impl Into<String>) {
        self.checks.push(Check {
            name: name.to_string(),
            passed: true,
            message: message.into(),
        });
    }

    /// Records a failed check.
    pub fn fail(&mut self, name: &str, message: impl Into<String>) {
        self.checks.push(Check {
            name: name.to_string(),
            passed: false,
            message: message.into(),
        });
    }

    /// Records `Ok(message)` as a pass and `Err(message)` as a failure.
    pub fn record(&mut self, name: &str, outcome: Result<String, String>) {
        match outcome {
            Ok(m) => self.pass(name, m),
            Err(m) => self.fail(name, m),
        }
    }

    /// True when every check passed (and there was at least one).
    pub fn passed(&self) -> bool {
        !self.checks.is_empty() && self.checks.iter().all(|c| c.passed)
    }

    /// The failed checks.
    pub fn failures(&self) -> Vec<&Check> {
        self.checks.iter().filter(|c| !c.passed).collect()
    }

    /// The check called `name`, if it ran.
    pub fn get(&self, name: &str) -> Option<&Check> {
        self.checks.iter().find(|c| c.name == name)
    }

    /// Panics with the whole report unless every check passed: the form a `#[test]` uses.
    #[track_caller]
    pub fn assert_passed(&self) {
        if !self.passed() {
            panic!("conformance failed:\n{self}");
        }
    }
}

impl fmt::Display for ConformanceReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let failed = self.checks.iter().filter(|c| !c.passed).count();
        writeln!(
            f,
            "{}: {} checks, {} failed",
            self.subject,
            self.checks.len(),
            failed
        )?;
        for c in &self.checks {
            writeln!(
                f,
                "  [{}] {}: {}",
                if c.passed { "pass" } else { "FAIL" },
                c.name,
                c.message
            )?;
        }
        Ok(())
    }
}
