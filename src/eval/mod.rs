//! The paper's evaluation (spec §7, `utils/eval_trans.py`, `GPT_eval_multi.py`, `VQ_eval.py`):
//! the test split reader and its sampling ([`dataset`]), T2M's word vectorizer ([`words`]), the
//! official metrics in f64 ([`metrics`], with the linear algebra FID needs in [`linalg`]), and
//! the repeated loop that fills Table 1 ([`protocol`]). The evaluator network itself is
//! [`crate::model::evaluator`].

pub mod dataset;
pub mod linalg;
pub mod metrics;
pub mod protocol;
pub mod words;
pub mod seams;
