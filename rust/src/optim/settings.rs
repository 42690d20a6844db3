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
}

pub const ALGORITHMS: [&str; 4] = ["pso", "iwo", "gwo", "bbo"];

impl Algorithm {
    /// Every algorithm, in [`ALGORITHMS`] order.
    pub const ALL: [Algorithm; 4] = [
        Algorithm::Pso,
        Algorithm::Iwo,
        Algorithm::Gwo,
        Algorithm::Bbo,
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
        }
    }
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
    /// Habitats kept unchanged each generation.
    pub elites: usize,
}

impl Default for BboSettings {
    fn default() -> Self {
        BboSettings {
            population: 30,
            i_max: 1.0,
            e_max: 1.0,
            m_max: 0.1,
            elites: 2,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "algorithm", rename_all = "lowercase")]
pub enum Settings {
    Pso(PsoSettings),
    Iwo(IwoSettings),
    Gwo(GwoSettings),
    Bbo(BboSettings),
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
        }
    }

    pub fn algorithm(&self) -> Algorithm {
        match self {
            Settings::Pso(_) => Algorithm::Pso,
            Settings::Iwo(_) => Algorithm::Iwo,
            Settings::Gwo(_) => Algorithm::Gwo,
            Settings::Bbo(_) => Algorithm::Bbo,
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
        };
        r.unwrap_or_default()
    }

    /// Update steps these settings need to spend `budget` evaluations: PSO
    /// and GWO `ceil(budget / population) - 1`; BBO
    /// `ceil((budget - population) / (population - elites))` (the elites are
    /// not re-evaluated); IWO by following its population's growth from the
    /// initial plants (seeds per plant as [`super::iwo::Iwo::seed_count`]
    /// gives them, the population capped at its maximum). At least 1.
    pub fn iterations_for_budget(&self, budget: usize) -> usize {
        let t = match self {
            Settings::Pso(PsoSettings { population, .. })
            | Settings::Gwo(GwoSettings { population, .. }) => {
                budget.div_ceil((*population).max(1)).saturating_sub(1)
            }
            Settings::Bbo(s) => budget
                .saturating_sub(s.population)
                .div_ceil(s.population.saturating_sub(s.elites).max(1)),
            Settings::Iwo(s) => {
                let mut m = s.initial_population.min(s.max_population);
                let (mut spent, mut t) = (m, 0);
                while spent < budget {
                    let seeds: usize = (0..m).map(|r| super::iwo::Iwo::seed_count(r, m, s)).sum();
                    if seeds == 0 {
                        break;
                    }
                    spent += seeds;
                    m = (m + seeds).min(s.max_population);
                    t += 1;
                }
                t
            }
        };
        t.max(1)
    }

    /// Rows of the initial population.
    pub fn initial_population(&self) -> usize {
        match self {
            Settings::Pso(s) => s.population,
            Settings::Iwo(s) => s.initial_population,
            Settings::Gwo(s) => s.population,
            Settings::Bbo(s) => s.population,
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
        }
    }
}
