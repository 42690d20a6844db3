//! Named, validated settings of each algorithm, with the paper's defaults
//! (Table 3, read as specification §10 says).

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    Pso,
    Iwo,
    Gwo,
    Bbo,
    De,
    Cmaes,
}

/// Every algorithm's name: the paper's four, then the two yardsticks.
pub const ALGORITHMS: [&str; 6] = ["pso", "iwo", "gwo", "bbo", "de", "cmaes"];

/// The paper's four algorithms (its study and Table 5).
pub const PAPER_ALGORITHMS: [&str; 4] = ["pso", "iwo", "gwo", "bbo"];

impl Algorithm {
    /// Every algorithm, in [`ALGORITHMS`] order.
    pub const ALL: [Algorithm; 6] = [
        Algorithm::Pso,
        Algorithm::Iwo,
        Algorithm::Gwo,
        Algorithm::Bbo,
        Algorithm::De,
        Algorithm::Cmaes,
    ];

    /// One line for users: the method and its source.
    pub fn description(self) -> &'static str {
        match self {
            Algorithm::Pso => {
                "particle swarm optimisation (Kennedy and Eberhart 1995), inertia w, clamp vmax"
            }
            Algorithm::Iwo => "invasive weed optimisation (Mehrabian and Lucas 2006)",
            Algorithm::Gwo => "grey wolf optimiser (Mirjalili et al. 2014)",
            Algorithm::Bbo => "biogeography-based optimisation (Simon 2008)",
            Algorithm::De => {
                "differential evolution (Storn and Price 1997; jDE: Brest et al. 2006)"
            }
            Algorithm::Cmaes => {
                "covariance matrix adaptation evolution strategy (Hansen and Ostermeier 2001)"
            }
        }
    }

    /// The setting a generic `population` argument sets (IWO: its maximum).
    pub fn population_setting(self) -> &'static str {
        match self {
            Algorithm::Iwo => "max_population",
            _ => "population",
        }
    }

    pub fn parse(name: &str) -> Result<Algorithm> {
        match name.to_ascii_lowercase().as_str() {
            "pso" => Ok(Algorithm::Pso),
            "iwo" => Ok(Algorithm::Iwo),
            "gwo" => Ok(Algorithm::Gwo),
            "bbo" => Ok(Algorithm::Bbo),
            "de" => Ok(Algorithm::De),
            "cmaes" | "cma-es" => Ok(Algorithm::Cmaes),
            _ => Err(Error::config(
                "algorithm",
                format!(
                    "unknown algorithm {name:?}; valid: {}",
                    ALGORITHMS.join(", ")
                ),
            )),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Pso => "pso",
            Algorithm::Iwo => "iwo",
            Algorithm::Gwo => "gwo",
            Algorithm::Bbo => "bbo",
            Algorithm::De => "de",
            Algorithm::Cmaes => "cmaes",
        }
    }
}

/// Particle swarm (Kennedy and Eberhart 1995) with inertia `w`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PsoSettings {
    pub population: usize,
    /// Inertia weight (Table 3's "random velocity weight" bound read as inertia).
    pub w: f64,
    /// Cognitive and social coefficients.
    pub c1: f64,
    pub c2: f64,
    /// Absolute velocity clamp per dimension.
    pub vmax: f64,
}

impl Default for PsoSettings {
    fn default() -> Self {
        PsoSettings {
            population: 30,
            w: 0.72,
            c1: 1.2,
            c2: 1.2,
            vmax: 0.72,
        }
    }
}

/// Grey wolf optimiser (Mirjalili et al. 2014).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GwoSettings {
    pub population: usize,
}

impl Default for GwoSettings {
    fn default() -> Self {
        GwoSettings { population: 30 }
    }
}

/// How IWO shares seeds among its plants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SeedRule {
    /// Linear in fitness between the worst and the best plant (the original).
    #[default]
    Fitness,
    /// Linear in rank.
    Rank,
}

/// Invasive weed optimisation (Mehrabian and Lucas 2006).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IwoSettings {
    pub initial_population: usize,
    pub max_population: usize,
    pub s_min: usize,
    pub s_max: usize,
    /// Non-linear modulation index of the sigma schedule.
    pub n: f64,
    /// Initial and final standard deviation, in parameter units.
    pub sigma_initial: f64,
    pub sigma_final: f64,
    /// Seeds linear in fitness (default, as the original) or in rank.
    pub seed_rule: SeedRule,
}

impl Default for IwoSettings {
    fn default() -> Self {
        IwoSettings {
            initial_population: 10,
            max_population: 30,
            s_min: 0,
            s_max: 5,
            n: 2.0,
            sigma_initial: 0.5,
            sigma_final: 0.001,
            seed_rule: SeedRule::Fitness,
        }
    }
}

/// How BBO keeps its elites.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Elitism {
    /// The elites are kept unchanged and not re-evaluated (the paper's text).
    #[default]
    PaperText,
    /// Every habitat changes and is evaluated; the previous elites then
    /// replace the worst (Simon's published BBO.m).
    SimonCode,
}

/// Biogeography-based optimisation (Simon 2008).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BboSettings {
    pub population: usize,
    /// Maximum immigration rate I.
    pub i_max: f64,
    /// Maximum emigration rate E.
    pub e_max: f64,
    /// Mutation probability per dimension.
    pub m_max: f64,
    /// Habitats kept each generation.
    pub elites: usize,
    /// How the elites are kept.
    pub elitism: Elitism,
}

impl Default for BboSettings {
    fn default() -> Self {
        BboSettings {
            population: 30,
            i_max: 1.0,
            e_max: 1.0,
            m_max: 0.1,
            elites: 2,
            elitism: Elitism::PaperText,
        }
    }
}

/// The mutation strategy of differential evolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum DeStrategy {
    /// `v = x_r1 + F (x_r2 - x_r3)`.
    #[default]
    #[serde(rename = "rand/1/bin")]
    Rand1Bin,
    /// `v = x_i + F (x_best - x_i) + F (x_r1 - x_r2)`.
    #[serde(rename = "current-to-best/1/bin")]
    CurrentToBest1Bin,
}

/// Differential evolution (Storn and Price 1997), binomial crossover,
/// optionally self-adaptive (jDE, Brest et al. 2006).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeSettings {
    pub population: usize,
    pub strategy: DeStrategy,
    /// Differential weight F.
    pub f: f64,
    /// Crossover rate CR.
    pub cr: f64,
    /// Self-adapt F and CR per individual (jDE: tau1 = tau2 = 0.1, F in
    /// [0.1, 1], CR in [0, 1]); `f` and `cr` are then the initial values.
    pub jde: bool,
}

impl Default for DeSettings {
    fn default() -> Self {
        DeSettings {
            population: 30,
            strategy: DeStrategy::Rand1Bin,
            f: 0.5,
            cr: 0.9,
            jde: false,
        }
    }
}

/// How CMA-ES keeps its samples in the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CmaBounds {
    /// pycma's default `BoundTransform`: a periodic linear-quadratic map of
    /// the unbounded search space onto the box.
    #[default]
    Transform,
    /// pycma's `BoundPenalty`: evaluate the sample repaired onto the box and
    /// add an adaptive quadratic penalty for the distance.
    Penalty,
}

/// CMA-ES (Hansen and Ostermeier 2001; Hansen 2016's tutorial), the
/// (mu/mu_w, lambda) strategy with cumulative step-size adaptation, in
/// coordinates scaled so the box is the unit cube.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CmaesSettings {
    /// lambda, the samples per generation (default `4 + floor(3 ln n)`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub population: Option<usize>,
    /// Initial step size, as a fraction of each dimension's range.
    pub sigma0: f64,
    pub bound_handling: CmaBounds,
    /// Restart with a doubled population whenever a stopping rule fires
    /// (IPOP-CMA-ES, Auger and Hansen 2005).
    pub ipop: bool,
}

impl Default for CmaesSettings {
    fn default() -> Self {
        CmaesSettings {
            population: None,
            sigma0: 0.3,
            bound_handling: CmaBounds::Transform,
            ipop: false,
        }
    }
}

impl CmaesSettings {
    /// lambda in dimension `n`.
    pub fn lambda(&self, n: usize) -> usize {
        self.population
            .unwrap_or_else(|| 4 + (3.0 * (n.max(1) as f64).ln()).floor() as usize)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "algorithm", rename_all = "lowercase")]
pub enum Settings {
    Pso(PsoSettings),
    Iwo(IwoSettings),
    Gwo(GwoSettings),
    Bbo(BboSettings),
    De(DeSettings),
    Cmaes(CmaesSettings),
}

/// Largest population any algorithm accepts (a typo must not allocate
/// gigabytes).
pub const MAX_POPULATION: usize = 100_000;
/// Most candidates IWO may sow in one iteration (`max_population x s_max`).
pub const MAX_SEEDS_PER_ITERATION: usize = 1_000_000;

impl Settings {
    /// Sizes that bound what one iteration allocates.
    fn check_sizes(&self) -> Result<()> {
        let (field, n) = match self {
            Settings::Pso(s) => ("pso.population", s.population),
            Settings::Gwo(s) => ("gwo.population", s.population),
            Settings::Bbo(s) => ("bbo.population", s.population),
            Settings::De(s) => ("de.population", s.population),
            Settings::Cmaes(s) => ("cmaes.population", s.population.unwrap_or(0)),
            Settings::Iwo(s) => {
                need(
                    s.initial_population <= MAX_POPULATION,
                    "iwo.initial_population",
                    format!("must be <= {MAX_POPULATION}, got {}", s.initial_population),
                )?;
                let sown = s.max_population.checked_mul(s.s_max);
                need(
                    sown.is_some_and(|v| v <= MAX_SEEDS_PER_ITERATION),
                    "iwo.s_max",
                    format!(
                        "max_population x s_max must be <= {MAX_SEEDS_PER_ITERATION} \
                         (seeds one iteration may sow), got {} x {}",
                        s.max_population, s.s_max
                    ),
                )?;
                ("iwo.max_population", s.max_population)
            }
        };
        need(
            n <= MAX_POPULATION,
            field,
            format!("must be <= {MAX_POPULATION}, got {n}"),
        )
    }
}

fn need(ok: bool, field: &str, msg: String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::config(field, msg))
    }
}

fn finite_nonneg(field: &str, v: f64) -> Result<()> {
    need(
        v.is_finite() && v >= 0.0,
        field,
        format!("must be finite and >= 0, got {v:?}"),
    )
}

impl Settings {
    pub fn default_for(a: Algorithm) -> Settings {
        match a {
            Algorithm::Pso => Settings::Pso(PsoSettings::default()),
            Algorithm::Iwo => Settings::Iwo(IwoSettings::default()),
            Algorithm::Gwo => Settings::Gwo(GwoSettings::default()),
            Algorithm::Bbo => Settings::Bbo(BboSettings::default()),
            Algorithm::De => Settings::De(DeSettings::default()),
            Algorithm::Cmaes => Settings::Cmaes(CmaesSettings::default()),
        }
    }

    pub fn algorithm(&self) -> Algorithm {
        match self {
            Settings::Pso(_) => Algorithm::Pso,
            Settings::Iwo(_) => Algorithm::Iwo,
            Settings::Gwo(_) => Algorithm::Gwo,
            Settings::Bbo(_) => Algorithm::Bbo,
            Settings::De(_) => Algorithm::De,
            Settings::Cmaes(_) => Algorithm::Cmaes,
        }
    }

    /// Parse `{name: value}` settings of `algorithm` (unknown names are an
    /// error listing the valid ones); missing names take the defaults.
    pub fn from_json(algorithm: &str, json: &str) -> Result<Settings> {
        let a = Algorithm::parse(algorithm)?;
        fn parse<T: serde::de::DeserializeOwned>(a: Algorithm, json: &str) -> Result<T> {
            let mut de = serde_json::Deserializer::from_str(json);
            serde_path_to_error::deserialize(&mut de).map_err(|e| {
                let path = e.path().to_string();
                let field = if path == "." {
                    a.name().to_string()
                } else {
                    format!("{}.{path}", a.name())
                };
                crate::config::serde_error(field, e.inner().to_string())
            })
        }
        let s = match a {
            Algorithm::Pso => Settings::Pso(parse(a, json)?),
            Algorithm::Iwo => Settings::Iwo(parse(a, json)?),
            Algorithm::Gwo => Settings::Gwo(parse(a, json)?),
            Algorithm::Bbo => Settings::Bbo(parse(a, json)?),
            Algorithm::De => Settings::De(parse(a, json)?),
            Algorithm::Cmaes => Settings::Cmaes(parse(a, json)?),
        };
        s.validate()?;
        Ok(s)
    }

    /// The settings as a JSON object (without the algorithm tag).
    pub fn to_json(&self) -> String {
        let r = match self {
            Settings::Pso(s) => serde_json::to_string(s),
            Settings::Iwo(s) => serde_json::to_string(s),
            Settings::Gwo(s) => serde_json::to_string(s),
            Settings::Bbo(s) => serde_json::to_string(s),
            Settings::De(s) => serde_json::to_string(s),
            Settings::Cmaes(s) => serde_json::to_string(s),
        };
        r.unwrap_or_default()
    }

    /// Rows of the initial population in dimension `dim`.
    pub fn initial_population(&self, dim: usize) -> usize {
        match self {
            Settings::Pso(s) => s.population,
            Settings::Iwo(s) => s.initial_population,
            Settings::Gwo(s) => s.population,
            Settings::Bbo(s) => s.population,
            Settings::De(s) => s.population,
            Settings::Cmaes(s) => s.lambda(dim),
        }
    }

    pub fn validate(&self) -> Result<()> {
        self.check_sizes()?;
        match self {
            Settings::Pso(s) => {
                need(
                    s.population >= 2,
                    "pso.population",
                    format!("must be >= 2, got {}", s.population),
                )?;
                finite_nonneg("pso.w", s.w)?;
                finite_nonneg("pso.c1", s.c1)?;
                finite_nonneg("pso.c2", s.c2)?;
                need(
                    s.vmax.is_finite() && s.vmax > 0.0,
                    "pso.vmax",
                    format!("must be finite and > 0, got {:?}", s.vmax),
                )
            }
            Settings::Gwo(s) => need(
                s.population >= 4,
                "gwo.population",
                format!(
                    "must be >= 4 (three leaders and one wolf), got {}",
                    s.population
                ),
            ),
            Settings::Iwo(s) => {
                need(
                    s.initial_population >= 1,
                    "iwo.initial_population",
                    format!("must be >= 1, got {}", s.initial_population),
                )?;
                need(
                    s.max_population >= s.initial_population,
                    "iwo.max_population",
                    format!(
                        "must be >= initial_population ({}), got {}",
                        s.initial_population, s.max_population
                    ),
                )?;
                need(
                    s.s_max >= s.s_min,
                    "iwo.s_max",
                    format!("must be >= s_min ({}), got {}", s.s_min, s.s_max),
                )?;
                need(
                    s.s_max >= 1,
                    "iwo.s_max",
                    format!("must be >= 1, got {}", s.s_max),
                )?;
                need(
                    s.n.is_finite() && s.n > 0.0,
                    "iwo.n",
                    format!("must be finite and > 0, got {:?}", s.n),
                )?;
                need(
                    s.sigma_initial.is_finite() && s.sigma_initial > 0.0,
                    "iwo.sigma_initial",
                    format!("must be finite and > 0, got {:?}", s.sigma_initial),
                )?;
                need(
                    s.sigma_final.is_finite()
                        && s.sigma_final >= 0.0
                        && s.sigma_final <= s.sigma_initial,
                    "iwo.sigma_final",
                    format!(
                        "must be in [0, sigma_initial = {:?}], got {:?}",
                        s.sigma_initial, s.sigma_final
                    ),
                )
            }
            Settings::Bbo(s) => {
                need(
                    s.population >= 2,
                    "bbo.population",
                    format!("must be >= 2, got {}", s.population),
                )?;
                for (f, v) in [
                    ("bbo.i_max", s.i_max),
                    ("bbo.e_max", s.e_max),
                    ("bbo.m_max", s.m_max),
                ] {
                    need(
                        v.is_finite() && (0.0..=1.0).contains(&v),
                        f,
                        format!("must be in [0, 1], got {v:?}"),
                    )?;
                }
                need(
                    s.elites < s.population,
                    "bbo.elites",
                    format!(
                        "must be below population ({}), got {}",
                        s.population, s.elites
                    ),
                )
            }
            Settings::De(s) => {
                need(
                    s.population >= 4,
                    "de.population",
                    format!(
                        "must be >= 4 (a target and three others), got {}",
                        s.population
                    ),
                )?;
                need(
                    s.f.is_finite() && s.f > 0.0 && s.f <= 2.0,
                    "de.f",
                    format!("must be in (0, 2], got {:?}", s.f),
                )?;
                need(
                    s.cr.is_finite() && (0.0..=1.0).contains(&s.cr),
                    "de.cr",
                    format!("must be in [0, 1], got {:?}", s.cr),
                )
            }
            Settings::Cmaes(s) => {
                if let Some(l) = s.population {
                    need(l >= 2, "cmaes.population", format!("must be >= 2, got {l}"))?;
                }
                need(
                    s.sigma0.is_finite() && s.sigma0 > 0.0 && s.sigma0 <= 1.0,
                    "cmaes.sigma0",
                    format!(
                        "must be in (0, 1] (a fraction of each range), got {:?}",
                        s.sigma0
                    ),
                )
            }
        }
    }
}
