//! Entropy search (Hennig & Schuler 2012) as the active learners use it — ACES (Metzen 2015) over
//! the BO-CPS GP and active FCPS-BO over the FCPS-BO one (DESIGN.md "Active learning (ACES) as the
//! authors built it"). A query is scored by how much a shot there is expected to lower the entropy
//! of p_opt, the distribution of where the best launch lies, summed over representer contexts.
//!
//! Per episode ([`EntropySearch::new`]): one pool of uniform θ; per representer context the best
//! fraction of the pool by posterior mean, a uniform subset of it, p_opt there by Monte Carlo
//! (argmax counts of joint posterior samples), and the representers drawn from that subset without
//! replacement weighted by it (their log weights `log u` enter the entropy
//! H = −Σ p (log p + log u), log 0 taken as −50). The random numbers are drawn once per episode and
//! shared by every context and every query (common random numbers).
//!
//! Per query ([`EntropySearch::loss`], many queries in one batch): a fantasised observation y at
//! the query conditions the GP on one more point. Its covariance part does not depend on y, and
//! samples of the conditioned posterior follow from the samples before it by the pathwise
//! (Matheron) update F' = F + c (y − f̃_q − ε)/(s_q² + σ_n²), where c is the posterior
//! cross-covariance of the representers with the query and f̃_q the query's latent drawn jointly
//! with F — no refactorisation, the same distribution as conditioning and resampling. A sample's
//! values are lines in the shift; its argmax at each fantasy is looked for only among its best
//! representer and the few not clearly below it at both ends of the fantasies' shifts (the others
//! stay below it in between), and a sample with none keeps its argmax. The loss is the mean over
//! fantasies of H' − H, summed over the contexts (ACES: the nearest ones to the query); lower is
//! better.

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

mod dots;
mod isa;
mod sampling;
mod scan;
#[cfg(test)]
mod tests;

use sampling::{add_to_rows, joint_argmax_frequencies, normals};
pub use sampling::{argmax_frequencies, entropy, pivoted_cholesky, weighted_without_replacement};
use scan::{Leader, Panels, project, scan};

use super::Settings;
use super::optimise::{Objective, Search, SearchBox, uniform_points};
use crate::gp::factor::Factor;
use crate::gp::{Gp, GpError, Outputs, Whitened};

/// log 0, as the entropy takes it.
pub const LOG_ZERO: f64 = -50.0;

/// Counts and sizes of one episode's entropy search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EsSpec {
    /// Uniform θ drawn per episode, shared by the contexts.
    pub pool: usize,
    /// Fraction of the pool kept per context, best by posterior mean.
    pub keep: f64,
    /// Points taken uniformly from those kept, where p_opt is first estimated.
    pub preselect: usize,
    /// Joint samples for that first estimate.
    pub preselect_samples: usize,
    /// Representers per context, drawn from the preselected points weighted by that estimate.
    pub representers: usize,
    /// Joint samples for p_opt at the representers.
    pub samples: usize,
    /// Fantasised observations per query.
    pub fantasies: usize,
    /// Fantasies drawn from the observation's predictive (latent variance plus noise); the
    /// authors drew them from the latent marginal alone.
    pub fantasy_with_noise: bool,
    /// Representer contexts per episode.
    pub contexts: usize,
    /// Only this many contexts, nearest the query in the kernel's metric, enter its loss (ACES:
    /// 8); `None`: all.
    pub nearest: Option<usize>,
    /// How the query is searched.
    pub search: Search,
}

impl EsSpec {
    /// The authors' counts (DESIGN.md), for `contexts` representer contexts of which `nearest`
    /// enter a query's loss; the query by DIRECT, 100 evaluations then 100 in a ±10 % box.
    pub const fn authors(contexts: usize, nearest: Option<usize>) -> Self {
        use super::direct::DirectOptions;
        Self {
            pool: 10_000,
            keep: 0.1,
            preselect: 200,
            preselect_samples: 4_000,
            representers: 40,
            samples: 1_000,
            fantasies: 10,
            fantasy_with_noise: false,
            contexts,
            nearest,
            search: Search::DirectTwice {
                first: DirectOptions::budget(100, 10),
                second: DirectOptions::budget(100, 10),
                half: 0.1,
            },
        }
    }
}

impl EsSpec {
    /// The search of `settings` for `contexts` representer contexts of which `nearest` enter a
    /// loss: the authors' ([`EsSpec::authors`]); tuned (and fixed) draws the fantasies from the
    /// observation's predictive, noise included, and estimates the representers' proposal from
    /// 1,000 samples instead of 4,000 (it only weighs the draw).
    pub fn of(settings: Settings, contexts: usize, nearest: Option<usize>) -> Self {
        let authors = Self::authors(contexts, nearest);
        match settings {
            Settings::Authors => authors,
            Settings::Tuned | Settings::Fixed => Self {
                fantasy_with_noise: true,
                preselect_samples: 1_000,
                ..authors
            },
        }
    }
}

/// One representer context: where its optimum may lie and how sure the model is.
#[derive(Debug, Clone)]
pub struct ContextBelief {
    /// The context part of the GP input (raw units; empty for FCPS-BO on the paper's cannon).
    pub prefix: Vec<f64>,
    /// Its column of the outputs (FCPS-BO: the context's re-scored rewards).
    pub column: usize,
    /// The representers, full GP inputs (row-major R × d).
    pub points: Vec<f64>,
    /// Their log proposal weights.
    pub log_u: Vec<f64>,
    /// p_opt over the representers (sums to 1).
    pub p_opt: Vec<f64>,
    /// H = −Σ p (log p + log u).
    pub entropy: f64,
    whitened: Whitened,
    /// W = L⁻¹ of the posterior covariance at the representers.
    w: DMatrix<f64>,
    /// Joint posterior samples at the representers, R × S.
    f: DMatrix<f64>,
    /// Per sample, its best representer (the lowest row among ties), how far below it the
    /// runner-up is and the sample's largest |value|.
    leaders: Vec<Leader>,
}

/// The pathwise update of a context's samples for one query: sample s moves by g·(y − ỹ_s).
struct Update {
    /// Cross-covariance over the observation's variance, per representer.
    g: Vec<f64>,
    /// The query latent's sd given the representers' values.
    rho: f64,
    /// Noise sd.
    sd_n: f64,
    /// The fantasies' sd.
    sd_f: f64,
}

impl Update {
    /// ỹ_s − m_q: the query's observation in sample s, drawn jointly with the representers'
    /// values through (W c)ᵀ z_s, plus its residual latent and its noise.
    fn observed(&self, az_s: f64, xi_s: f64, eta_s: f64) -> f64 {
        az_s + self.rho * xi_s + self.sd_n * eta_s
    }
}

/// One query's scan of one context's samples, as it goes: its update, the fantasies' values
/// less the query's mean (ascending), and the winners' counts so far ([`scan`]'s).
struct Scanned {
    u: Update,
    ys: Vec<f64>,
    /// Fantasy-major, R per fantasy.
    counts: Vec<usize>,
    /// Per representer, the samples it led without rivals.
    stay: Vec<usize>,
}

impl Scanned {
    /// Before any sample, for `r` representers and the fantasies' normals `fantasy_z`.
    fn new(u: Update, fantasy_z: &[f64], r: usize) -> Self {
        Self {
            ys: fantasy_z.iter().map(|z| z * u.sd_f).collect(),
            counts: vec![0; r * fantasy_z.len()],
            stay: vec![0; r],
            u,
        }
    }
}

/// Samples a query's scan takes at once ([`EntropySearch::loss`]): 40 representers' F and Z
/// over 256 samples are 160 kB, within a core's L2 cache beside the scan's own.
const SAMPLE_BLOCK: usize = 256;

/// One episode's entropy search over a GP.
pub struct EntropySearch<'a> {
    gp: &'a Gp,
    outputs: Outputs,
    spec: EsSpec,
    /// The representer contexts.
    pub contexts: Vec<ContextBelief>,
    /// Per context, its prefix in the kernel's metric (for `nearest`).
    located: Vec<Vec<f64>>,
    /// Common random numbers: R × S normals behind every context's samples; per sample the
    /// normals of the query's residual latent and of its noise; one normal per fantasy. `panels`
    /// holds Z as [`project`] reads it.
    z: DMatrix<f64>,
    panels: Panels,
    xi: Vec<f64>,
    eta: Vec<f64>,
    fantasy_z: Vec<f64>,
    /// Per count k of S samples: k / S and its logarithm (floored at [`LOG_ZERO`]).
    log_freq: Vec<(f64, f64)>,
}

impl<'a> EntropySearch<'a> {
    /// One episode's beliefs: `contexts` are (prefix, output column) pairs; `theta_box` the box
    /// the θ pool is drawn from (the GP input is prefix then θ).
    pub fn new(
        gp: &'a Gp,
        outputs: Outputs,
        contexts: &[(Vec<f64>, usize)],
        theta_box: &SearchBox,
        spec: EsSpec,
        rng: &mut dyn Rng,
    ) -> Result<Self, GpError> {
        let td = theta_box.dim();
        let pool = uniform_points(theta_box, None, 1.0, spec.pool.max(1), rng);
        let means = gp.pool_means(&outputs, contexts, &pool, td)?;
        let keep = ((spec.keep * spec.pool as f64).ceil() as usize)
            .clamp(spec.preselect.min(spec.pool).max(1), spec.pool.max(1));
        let pre_z = normals(spec.preselect, spec.preselect_samples, rng);
        let z = normals(spec.representers, spec.samples, rng);
        let xi = normals(1, spec.samples, rng).iter().copied().collect();
        let eta = normals(1, spec.samples, rng).iter().copied().collect();
        let mut fantasy_z: Vec<f64> = normals(1, spec.fantasies, rng).iter().copied().collect();
        fantasy_z.sort_by(f64::total_cmp);
        let mut beliefs = Vec::with_capacity(contexts.len());
        for (c, (prefix, column)) in contexts.iter().enumerate() {
            // The `keep` best by mean, best first, ties in pool order: a partial selection, then
            // a sort of those alone (the same order as a stable sort of the whole pool).
            let mut order: Vec<usize> = (0..pool.len() / td).collect();
            let by_mean =
                |a: &usize, b: &usize| means[(c, *b)].total_cmp(&means[(c, *a)]).then(a.cmp(b));
            if order.len() > keep {
                order.select_nth_unstable_by(keep, by_mean);
                order.truncate(keep);
            }
            order.sort_by(by_mean);
            let chosen: Vec<usize> =
                rand::seq::index::sample(rng, order.len(), spec.preselect.min(order.len()))
                    .into_iter()
                    .map(|k| order[k])
                    .collect();
            let pre_points: Vec<f64> = chosen
                .iter()
                .flat_map(|&k| prefix.iter().chain(&pool[td * k..td * (k + 1)]).copied())
                .collect();
            let pre_w = gp.whiten(&pre_points)?;
            let pre_p = joint_argmax_frequencies(gp, &outputs, *column, &pre_w, &pre_z)?;
            let picked = weighted_without_replacement(&pre_p, spec.representers, rng);
            let d = prefix.len() + td;
            let points: Vec<f64> = picked
                .iter()
                .flat_map(|&k| pre_points[d * k..d * (k + 1)].iter().copied())
                .collect();
            let log_u: Vec<f64> = picked
                .iter()
                .map(|&k| pre_p[k].ln().max(LOG_ZERO))
                .collect();
            beliefs.push(ContextBelief::new(
                gp, &outputs, prefix, *column, points, log_u, &z,
            )?);
        }
        let located = contexts.iter().map(|(p, _)| locate(gp, p)).collect();
        Ok(Self {
            gp,
            outputs,
            spec,
            contexts: beliefs,
            located,
            panels: Panels::new(&z),
            z,
            xi,
            eta,
            fantasy_z,
            log_freq: (0..=spec.samples)
                .map(|k| {
                    let p = k as f64 / spec.samples.max(1) as f64;
                    (p, p.ln().max(LOG_ZERO))
                })
                .collect(),
        })
    }

    /// The loss of each query (GP inputs, row-major): Σ over its contexts of the mean over
    /// fantasies of H' − H. Lower is better; 0 for a query that cannot move p_opt.
    pub fn loss(&self, queries: &[f64]) -> Result<Vec<f64>, GpError> {
        let wq = self.gp.whiten(queries)?;
        let q = wq.len();
        let s2 = self.gp.var_whitened(&wq);
        let d = self.gp.spec().kernel.length_scales.len();
        let members: Vec<Vec<usize>> = (0..q)
            .map(|j| self.members(&queries[d * j..d * (j + 1)]))
            .collect();
        let mut loss = vec![0.0; q];
        for (c, belief) in self.contexts.iter().enumerate() {
            if !members.iter().any(|m| m.contains(&c)) {
                continue;
            }
            let cc = self.gp.cross_cov(&belief.whitened, &wq);
            // W c for every query of the batch (the product's rounding depends on its width),
            // (W c)ᵀ z_s only for the queries this context enters (ACES: 8 of 20 contexts).
            let a = &belief.w * &cc;
            let mut scans: Vec<(usize, Option<Scanned>)> = (0..q)
                .filter(|j| members[*j].contains(&c))
                .map(|j| {
                    let a_j = a.column(j);
                    let update = self.update(s2[j], cc.column(j).as_slice(), a_j.norm_squared());
                    (
                        j,
                        update.map(|u| Scanned::new(u, &self.fantasy_z, belief.p_opt.len())),
                    )
                })
                .collect();
            self.scan_blocks(belief, &a, &mut scans);
            for (j, scanned) in scans {
                loss[j] += scanned.map_or(0.0, |s| self.mean_change(belief, s));
            }
        }
        Ok(loss)
    }

    /// The contexts entering a query's loss: all, or the `nearest` in the kernel's metric.
    fn members(&self, query: &[f64]) -> Vec<usize> {
        let all: Vec<usize> = (0..self.contexts.len()).collect();
        let Some(k) = self.spec.nearest else {
            return all;
        };
        let at = locate(self.gp, &query[..self.located.first().map_or(0, Vec::len)]);
        let dist = |c: usize| -> f64 {
            self.located[c]
                .iter()
                .zip(&at)
                .map(|(a, b)| (a - b).powi(2))
                .sum()
        };
        let mut order = all;
        order.sort_by(|&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)));
        order.truncate(k);
        order
    }

    /// The pathwise update of one context's samples for a query: `s2_q` its latent variance, `c`
    /// its cross-covariance with the representers, `a2` = |W c|². `None` when the query cannot
    /// move them (no covariance, or nothing random at the query).
    fn update(&self, s2_q: f64, c: &[f64], a2: f64) -> Option<Update> {
        let noise_var = self.gp.spec().noise_sd.powi(2);
        let v_y = s2_q + noise_var;
        if v_y <= 0.0 || c.iter().all(|&x| x == 0.0) {
            return None;
        }
        Some(Update {
            g: c.iter().map(|x| x / v_y).collect(),
            rho: (s2_q - a2).max(0.0).sqrt(),
            sd_n: noise_var.sqrt(),
            sd_f: if self.spec.fantasy_with_noise {
                v_y.sqrt()
            } else {
                s2_q.sqrt()
            },
        })
    }

    /// Joint samples at context `c`'s representers (R × S) after observing `y` at `query` (a GP
    /// input): the pathwise update the loss applies to every fantasy, for one given value.
    pub fn fantasy_samples(
        &self,
        c: usize,
        query: &[f64],
        y: f64,
    ) -> Result<DMatrix<f64>, GpError> {
        let b = &self.contexts[c];
        let wq = self.gp.whiten(query)?;
        let m_q = self.gp.mean_whitened(&self.outputs, &wq)?[(b.column, 0)];
        let s2 = self.gp.var_whitened(&wq)[0];
        let cc = self.gp.cross_cov(&b.whitened, &wq);
        let a = &b.w * &cc;
        let az = a.tr_mul(&self.z.rows(0, b.w.nrows()));
        let mut f = b.f.clone();
        if let Some(u) = self.update(s2, cc.as_slice(), a.norm_squared()) {
            for (s, mut col) in f.column_iter_mut().enumerate() {
                let delta = (y - m_q) - u.observed(az[(0, s)], self.xi[s], self.eta[s]);
                for (v, g) in col.iter_mut().zip(&u.g) {
                    *v += g * delta;
                }
            }
        }
        Ok(f)
    }

    /// Each query's scan of one context's samples (`scans`, by the query's column of `a` = W c;
    /// `None` for a query that cannot move them), a block of [`SAMPLE_BLOCK`] samples at a time
    /// for every query in turn, so that the block's F and Z are read from the cache by all but
    /// the first. A sample's scan is its own, so the counts are those of one pass over all.
    fn scan_blocks(
        &self,
        b: &ContextBelief,
        a: &DMatrix<f64>,
        scans: &mut [(usize, Option<Scanned>)],
    ) {
        let (r, s_n) = b.f.shape();
        if r == 0 || self.fantasy_z.is_empty() {
            return;
        }
        let mut base = vec![0.0; SAMPLE_BLOCK.min(s_n)];
        for from in (0..s_n).step_by(SAMPLE_BLOCK) {
            let to = (from + SAMPLE_BLOCK).min(s_n);
            let base = &mut base[..to - from];
            for (j, scanned) in scans.iter_mut() {
                let Some(sc) = scanned else {
                    continue;
                };
                // ỹ_s − m_q: the query's observation in each sample, jointly with F's column;
                // the shift of fantasy j is y_j − ỹ_s, ascending with the sorted fantasy normals.
                project(a.column(*j).as_slice(), &self.panels, from, base);
                let noise = self.xi[from..to].iter().zip(&self.eta[from..to]);
                for (v, (xi, eta)) in base.iter_mut().zip(noise) {
                    *v = sc.u.observed(*v, *xi, *eta);
                }
                scan(
                    &b.f.as_slice()[from * r..to * r],
                    &b.leaders[from..to],
                    &sc.u.g,
                    base,
                    &sc.ys,
                    &mut sc.counts,
                    &mut sc.stay,
                );
            }
        }
    }

    /// One context's mean change of entropy over the fantasies of one query, from its scan: the
    /// fantasy y = m_q + z σ and the sample's ỹ = m_q + … share the query's mean, so only their
    /// difference entered.
    fn mean_change(&self, b: &ContextBelief, scanned: Scanned) -> f64 {
        let r = b.p_opt.len();
        let jn = self.fantasy_z.len();
        if jn == 0 || r == 0 {
            return 0.0;
        }
        let Scanned {
            mut counts, stay, ..
        } = scanned;
        for row in counts.chunks_exact_mut(r) {
            for (c, k) in row.iter_mut().zip(&stay) {
                *c += k;
            }
        }
        let mut total = 0.0;
        for j in 0..jn {
            total += self.count_entropy(&counts[j * r..(j + 1) * r], &b.log_u) - b.entropy;
        }
        total / jn.max(1) as f64
    }

    /// [`entropy`] of the frequencies `counts / S` (S samples), to the bit: p log p of a count
    /// taken from a table made once per search, not a logarithm per representer and fantasy.
    fn count_entropy(&self, counts: &[usize], log_u: &[f64]) -> f64 {
        -counts
            .iter()
            .zip(log_u)
            .filter(|(k, _)| **k > 0)
            .map(|(&k, lu)| {
                let (p, log_p) = self.log_freq[k];
                p * (log_p + lu)
            })
            .sum::<f64>()
    }
}

impl ContextBelief {
    fn new(
        gp: &Gp,
        outputs: &Outputs,
        prefix: &[f64],
        column: usize,
        points: Vec<f64>,
        log_u: Vec<f64>,
        z: &DMatrix<f64>,
    ) -> Result<Self, GpError> {
        let whitened = gp.whiten(&points)?;
        let r = whitened.len();
        let mean = gp.mean_whitened(outputs, &whitened)?;
        let mut cov = gp.cov(&whitened);
        let floor = 1e-10 * gp.spec().kernel.signal_sd.powi(2);
        for i in 0..r {
            cov[(i, i)] += floor;
        }
        let factor = Factor::new(&cov)?;
        let mut f = factor.l() * z.rows(0, r);
        let offsets: Vec<f64> = mean.row(column).iter().copied().collect();
        add_to_rows(&mut f, &offsets);
        let p_opt = argmax_frequencies(&f);
        let leaders = f.column_iter().map(|c| Leader::of(c.as_slice())).collect();
        Ok(Self {
            prefix: prefix.to_vec(),
            column,
            entropy: entropy(&p_opt, &log_u),
            points,
            log_u,
            p_opt,
            whitened,
            w: factor.w(),
            f,
            leaders,
        })
    }
}

/// A prefix in the kernel's metric: scaled, over the length scales of its dimensions.
fn locate(gp: &Gp, prefix: &[f64]) -> Vec<f64> {
    let s = gp.spec();
    prefix
        .iter()
        .enumerate()
        .map(|(i, x)| (x - s.scaling.offset[i]) * s.scaling.scale[i] / s.kernel.length_scales[i])
        .collect()
}

/// The search's objective: minus the loss (so the optimiser maximises), over GP inputs. Not
/// differentiable (p_opt is a frequency): searched by DIRECT or by batched candidates only.
pub struct NegLoss<'s, 'a> {
    /// The episode's search.
    pub es: &'s EntropySearch<'a>,
}

impl Objective for NegLoss<'_, '_> {
    fn values(&self, points: &[f64]) -> Vec<f64> {
        match self.es.loss(points) {
            Ok(l) => l.into_iter().map(|v| -v).collect(),
            Err(_) => {
                vec![f64::NEG_INFINITY; points.len() / self.es.gp.spec().kernel.length_scales.len()]
            }
        }
    }

    fn value_grad(&self, x: &[f64]) -> (f64, Vec<f64>) {
        (self.values(x)[0], vec![0.0; x.len()])
    }
}
