//! The train / validation split: by recording, never by sample, so that no validation agent was
//! seen in training. The default puts every tenth recording (by name) into validation — for the
//! 30 simulated recordings DJI_0010, DJI_0020 and DJI_0030, the paper's 9 : 1 ratio.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SplitName {
    Train,
    Val,
    All,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Split {
    pub train: Vec<String>,
    pub val: Vec<String>,
}

impl Split {
    /// The default split of `names`; with fewer than ten recordings the last one is validation
    /// (and a single recording is validation only).
    pub fn by_tenths(names: &[String]) -> Split {
        let mut sorted = names.to_vec();
        sorted.sort();
        let mut val: Vec<String> = sorted.iter().enumerate().filter(|(i, _)| (i + 1) % 10 == 0).map(|(_, n)| n.clone()).collect();
        if val.is_empty()
            && let Some(last) = sorted.last()
        {
            val.push(last.clone());
        }
        let train = sorted.into_iter().filter(|n| !val.contains(n)).collect();
        Split { train, val }
    }

    /// `val` as validation, the other recordings of `names` as training.
    pub fn with_val(names: &[String], val: &[String]) -> crate::Result<Split> {
        if let Some(unknown) = val.iter().find(|v| !names.contains(v)) {
            return Err(crate::Error::Invalid(format!(
                "--val names recording {unknown}, which is not in the data (have: {})",
                names.join(", ")
            )));
        }
        let mut train: Vec<String> = names.iter().filter(|n| !val.contains(n)).cloned().collect();
        train.sort();
        let mut val = val.to_vec();
        val.sort();
        Ok(Split { train, val })
    }

    /// `val` as validation when given, else the default split.
    pub fn choose(names: &[String], val: &[String]) -> crate::Result<Split> {
        if val.is_empty() { Ok(Split::by_tenths(names)) } else { Split::with_val(names, val) }
    }

    pub fn contains(&self, which: SplitName, name: &str) -> bool {
        match which {
            SplitName::Train => self.train.iter().any(|n| n == name),
            SplitName::Val => self.val.iter().any(|n| n == name),
            SplitName::All => true,
        }
    }
}

/// FNV-1a (64 bit) of `bytes`, as 16 hex digits: names the exact data a number came from.
pub fn content_hash(bytes: &[u8]) -> String {
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ *b as u64).wrapping_mul(0x0000_0100_0000_01b3));
    format!("{hash:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_split_is_every_tenth_recording() {
        let names: Vec<String> = (1..=30).map(|i| format!("DJI_{i:04}")).collect();
        let split = Split::by_tenths(&names);
        assert_eq!(split.val, ["DJI_0010", "DJI_0020", "DJI_0030"]);
        assert_eq!(split.train.len(), 27);
        let few = Split::by_tenths(&names[..3]);
        assert_eq!((few.train.len(), few.val.as_slice()), (2, &["DJI_0003".to_string()][..]));
        assert!(Split::with_val(&names, &["DJI_0099".into()]).is_err());
    }

    #[test]
    fn hash_changes_with_content() {
        assert_ne!(content_hash(b"abc"), content_hash(b"abd"));
        assert_eq!(content_hash(b""), "cbf29ce484222325");
    }
}
