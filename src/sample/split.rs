//! The train / validation / test split: by recording, never by sample, so that no evaluated agent
//! was seen in training. The default puts every tenth recording (by name) into validation and the
//! fifth of every ten into test — for the 30 simulated recordings DJI_0010, DJI_0020, DJI_0030 and
//! DJI_0005, DJI_0015, DJI_0025, the paper's 8 : 1 : 1. Test is reserved for published figures: no
//! training step, early stop, epoch count or model choice reads it.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SplitName {
    Train,
    Val,
    Test,
    All,
}

impl SplitName {
    pub fn name(self) -> &'static str {
        match self {
            SplitName::Train => "train",
            SplitName::Val => "val",
            SplitName::Test => "test",
            SplitName::All => "all",
        }
    }

    /// The three parts, in order.
    pub const PARTS: [SplitName; 3] = [SplitName::Train, SplitName::Val, SplitName::Test];
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Split {
    pub train: Vec<String>,
    pub val: Vec<String>,
    /// Absent from caches and models made before there was a test split.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub test: Vec<String>,
}

impl Split {
    /// The default split of `names`. With fewer than ten recordings the last one is validation
    /// and (from three on) the one before it test; a single recording is validation only.
    pub fn by_tenths(names: &[String]) -> Split {
        let mut sorted = names.to_vec();
        sorted.sort();
        let n = sorted.len();
        let pick = |keep: &dyn Fn(usize) -> bool| -> Vec<String> {
            sorted.iter().enumerate().filter(|(i, _)| keep(*i)).map(|(_, s)| s.clone()).collect()
        };
        let (val, test) = if n >= 10 {
            (pick(&|i| (i + 1) % 10 == 0), pick(&|i| (i + 1) % 10 == 5))
        } else {
            (pick(&|i| i + 1 == n), pick(&|i| n >= 3 && i + 2 == n))
        };
        let train = sorted.into_iter().filter(|s| !val.contains(s) && !test.contains(s)).collect();
        Split { train, val, test }
    }

    /// `val` and `test` as given (each the default when empty), the other recordings training.
    pub fn choose(names: &[String], val: &[String], test: &[String]) -> crate::Result<Split> {
        let default = Split::by_tenths(names);
        for (flag, given) in [("val", val), ("test", test)] {
            if let Some(unknown) = given.iter().find(|v| !names.contains(v)) {
                return Err(crate::Error::Invalid(format!(
                    "the {flag} recordings name {unknown}, which is not in the data (have: {})",
                    names.join(", ")
                )));
            }
        }
        if let Some(both) = val.iter().find(|v| test.contains(v)) {
            return Err(crate::Error::Invalid(format!("recording {both} is named for both validation and test")));
        }
        let sorted = |v: &[String]| {
            let mut v = v.to_vec();
            v.sort();
            v
        };
        let val = if val.is_empty() { default.val.into_iter().filter(|v| !test.contains(v)).collect() } else { sorted(val) };
        let test = if test.is_empty() { default.test.into_iter().filter(|t| !val.contains(t)).collect() } else { sorted(test) };
        let mut train: Vec<String> = names.iter().filter(|n| !val.contains(n) && !test.contains(n)).cloned().collect();
        train.sort();
        Ok(Split { train, val, test })
    }

    /// The split given by folders: every recording named `train/…`, `val/…` or `test/…`.
    pub fn by_folders(names: &[String]) -> Option<Split> {
        let mut split = Split { train: Vec::new(), val: Vec::new(), test: Vec::new() };
        for name in names {
            match name.split_once('/').map(|(folder, _)| folder) {
                Some("train") => split.train.push(name.clone()),
                Some("val") => split.val.push(name.clone()),
                Some("test") => split.test.push(name.clone()),
                _ => return None,
            }
        }
        [&mut split.train, &mut split.val, &mut split.test].into_iter().for_each(|v| v.sort());
        Some(split)
    }

    pub fn names(&self, which: SplitName) -> Vec<String> {
        match which {
            SplitName::Train => self.train.clone(),
            SplitName::Val => self.val.clone(),
            SplitName::Test => self.test.clone(),
            SplitName::All => self.train.iter().chain(&self.val).chain(&self.test).cloned().collect(),
        }
    }

    /// The part that recording `name` belongs to.
    pub fn part_of(&self, name: &str) -> Option<SplitName> {
        SplitName::PARTS.into_iter().find(|&p| self.contains(p, name))
    }

    pub fn contains(&self, which: SplitName, name: &str) -> bool {
        let has = |v: &[String]| v.iter().any(|n| n == name);
        match which {
            SplitName::Train => has(&self.train),
            SplitName::Val => has(&self.val),
            SplitName::Test => has(&self.test),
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

    fn names(n: usize) -> Vec<String> {
        (1..=n).map(|i| format!("DJI_{i:04}")).collect()
    }

    #[test]
    fn default_split_is_every_tenth_and_every_fifth_of_ten() {
        let split = Split::by_tenths(&names(30));
        assert_eq!(split.val, ["DJI_0010", "DJI_0020", "DJI_0030"]);
        assert_eq!(split.test, ["DJI_0005", "DJI_0015", "DJI_0025"]);
        assert_eq!(split.train.len(), 24);
        let few = Split::by_tenths(&names(3));
        assert_eq!(
            (few.train.as_slice(), few.val.as_slice(), few.test.as_slice()),
            (&["DJI_0001".to_string()][..], &["DJI_0003".to_string()][..], &["DJI_0002".to_string()][..])
        );
        let one = Split::by_tenths(&names(1));
        assert!(one.train.is_empty() && one.test.is_empty() && one.val.len() == 1);
    }

    #[test]
    fn chosen_splits_are_checked_and_never_overlap() {
        let all = names(30);
        assert!(Split::choose(&all, &["DJI_0099".into()], &[]).is_err());
        assert!(Split::choose(&all, &["DJI_0001".into()], &["DJI_0001".into()]).is_err());
        // Naming the default validation recording for test moves it out of validation.
        let s = Split::choose(&all, &[], &["DJI_0010".into()]).unwrap();
        assert_eq!(
            (s.val.as_slice(), s.test.as_slice()),
            (&["DJI_0020".to_string(), "DJI_0030".into()][..], &["DJI_0010".to_string()][..])
        );
        assert_eq!(s.train.len(), 27);
    }

    #[test]
    fn folders_define_the_split() {
        let n: Vec<String> = ["train/a", "train/b", "val/c", "test/d"].map(String::from).into();
        let s = Split::by_folders(&n).unwrap();
        assert_eq!((s.train.len(), s.val, s.test), (2, vec!["val/c".to_string()], vec!["test/d".to_string()]));
        assert!(Split::by_folders(&["a".to_string()]).is_none());
    }

    #[test]
    fn hash_changes_with_content() {
        assert_ne!(content_hash(b"abc"), content_hash(b"abd"));
        assert_eq!(content_hash(b""), "cbf29ce484222325");
    }
}
