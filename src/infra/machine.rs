//! The machine a figure came from: lavapipe's speed depends on the CPU (the same build ran ~4× slower
//! on an AMD EPYC than on the developers' first machine), so benchmarks and manifests record it.

use serde::{Deserialize, Serialize};

/// The CPU this process runs on.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Machine {
    /// `model name` of /proc/cpuinfo ("unknown" elsewhere).
    pub cpu_model: String,
    /// `cpu family` and `model` of /proc/cpuinfo, which tell CPU generations apart where the name
    /// does not (a virtual machine's "AMD EPYC").
    pub cpu_family: Option<u32>,
    pub cpu_model_number: Option<u32>,
    /// Threads this process may run at once.
    pub cores: usize,
}

/// Threads this process may run at once (at least 1).
pub fn threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

impl Machine {
    pub fn this() -> Self {
        let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        Self::from_cpuinfo(&info, threads())
    }

    /// Reads the first processor's entries of a /proc/cpuinfo text.
    pub fn from_cpuinfo(info: &str, cores: usize) -> Self {
        let field = |key: &str| {
            info.lines().find_map(|l| {
                let (k, v) = l.split_once(':')?;
                (k.trim() == key).then(|| v.trim().to_string())
            })
        };
        Self {
            cpu_model: field("model name").unwrap_or_else(|| "unknown".into()),
            cpu_family: field("cpu family").and_then(|v| v.parse().ok()),
            cpu_model_number: field("model").and_then(|v| v.parse().ok()),
            cores,
        }
    }

    /// "AMD EPYC (family 25, model 1), 2 cores".
    pub fn describe(&self) -> String {
        match (self.cpu_family, self.cpu_model_number) {
            (Some(f), Some(m)) => format!("{} (family {f}, model {m}), {} cores", self.cpu_model, self.cores),
            _ => format!("{}, {} cores", self.cpu_model, self.cores),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_first_processor() {
        let info = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 1\nmodel name\t: AMD EPYC\n\nprocessor\t: 1\nmodel name\t: other\n";
        let m = Machine::from_cpuinfo(info, 2);
        assert_eq!(m.describe(), "AMD EPYC (family 25, model 1), 2 cores");
        assert_eq!(Machine::from_cpuinfo("", 4).describe(), "unknown, 4 cores");
    }
}
