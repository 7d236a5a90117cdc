//! Scenario files (TOML): everything a run needs, validated, with errors that name the file, the
//! line and the field.
//!
//! The same [`Scenario`] travels on the wire (the world's `world/scenario` queryable), so it uses
//! only bincode-friendly serde shapes (plain structs and unit enums).

use std::f64::consts::PI;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::spans::Spans;
use stmr_proto::Invalid;

/// A whole run: swarm size, initial conditions, controller, dwell gate, rendering, limits, time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name; run directories are `runs/<name>-<seed>/`. In a file it defaults to the
    /// file's name without `.toml`.
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Number of agents N (ids 0..N−1): the one key every scenario must give.
    pub agents: u32,
    /// Seed of the initial conditions (and of any noise).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Step length (s).
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Simulated duration (s); the run has round(duration / dt) steps.
    #[serde(default = "default_duration")]
    pub duration: f64,
    /// Forward speed (m/s): constant for the STMR controllers, initial for every agent.
    #[serde(default = "default_speed")]
    pub speed: f64,
    #[serde(default)]
    pub initial: Initial,
    #[serde(default)]
    pub controller: Controller,
    /// Per-agent controllers, applied in order (a later entry wins).
    #[serde(default)]
    pub overrides: Vec<Override>,
    #[serde(default)]
    pub dwell: Dwell,
    #[serde(default)]
    pub render: Render,
    #[serde(default)]
    pub limits: Limits,
    /// Imperfect perception (noise and latency); off by default.
    #[serde(default)]
    pub sensing: Sensing,
    /// The camera of `render.flow = "image"`: what it sees and how flow is measured on it.
    #[serde(default)]
    pub camera: Camera,
    /// What the monitor's graphs are built from.
    #[serde(default)]
    pub monitor: Monitor,
    /// Bodies that cannot overlap, and the arena's walls; off by default.
    #[serde(default)]
    pub contact: Contact,
}

/// Contact between bodies: discs of `radius` that cannot interpenetrate. After each step every
/// overlapping pair is moved apart along the line of their centres, each by half the overlap,
/// headings and commands unchanged: robots that drive into each other slide along each other
/// (the component of their motion into the other is lost). With an arena, a disc that would
/// cross a wall is held against it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Contact {
    pub enabled: bool,
    /// Disc radius (m); `None` means `render.radius` (the body the others see).
    pub radius: Option<f64>,
    /// The arena's width and height (m), centred on the initial square's centre; 0 for no walls.
    pub arena_width: f64,
    pub arena_height: f64,
}

/// What the monitor (and every report of the run) computes its graphs from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Monitor {
    /// Which weight of the attention edges G(t), G∪ and the attentional work use: `coupling`
    /// (the law's coupling coefficient, the default) or `feedback` (the magnitude of the term
    /// each agent took from that neighbour at that tick).
    pub weights: stmr_proto::EdgeWeight,
}

fn default_seed() -> u64 {
    1
}

/// The defaults of `proto/config/scenarios/default.toml`: 20 Hz, 50 s, 0.10 m/s.
fn default_dt() -> f64 {
    0.05
}

fn default_duration() -> f64 {
    50.0
}

fn default_speed() -> f64 {
    0.10
}

/// A scenario's name from its file: the file name without `.toml`, with any character a run
/// directory's name may not hold replaced by `-`.
fn name_from_source(source: &str) -> String {
    let stem = std::path::Path::new(source).file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let name: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '-' }).collect();
    if name.is_empty() { "scenario".to_owned() } else { name }
}

/// Initial-condition generator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    pub kind: InitialKind,
    /// Side L (m) of the square positions are drawn from (kind = "square").
    pub side: f64,
    /// Centre of that square (m).
    pub center_x: f64,
    pub center_y: f64,
    /// How headings are drawn (kind = "square").
    pub headings: Headings,
    /// The common heading (rad) when `headings = "aligned"` or `"spread"`.
    pub theta: f64,
    /// Explicit poses, one per agent in id order (kind = "poses").
    pub poses: Vec<InitialPose>,
    /// Half-width s (rad, 0…π) of the headings when `headings = "spread"`: uniform in
    /// [θ − s, θ + s]. 0 is aligned; π is uniform around the circle.
    pub spread: f64,
    /// Least distance (m) between two agents' centres at tick 0; 0 for none. Positions are drawn
    /// again until they keep it (kind = "square"), or must keep it (kind = "poses").
    pub min_separation: f64,
}

impl Default for Initial {
    fn default() -> Self {
        Self {
            kind: InitialKind::Square,
            side: 3.0,
            center_x: 0.0,
            center_y: 0.0,
            headings: Headings::Uniform,
            theta: 0.0,
            poses: Vec::new(),
            spread: PI,
            min_separation: 0.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InitialKind {
    /// Positions uniform in a square of side L, headings per `headings`.
    Square,
    /// Explicit list of poses.
    Poses,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Headings {
    /// Uniform in (−π, π].
    Uniform,
    /// All equal to `initial.theta`.
    Aligned,
    /// Uniform within ±`initial.spread` of `initial.theta`.
    Spread,
}

/// One explicit initial pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialPose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    /// Initial forward speed (m/s); `None`: the scenario's `speed`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v: Option<f64>,
}

/// Which controller, and its parameters. Each field is used by the kinds named in its doc.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Controller {
    pub kind: ControllerKind,
    /// Main gain: K of pursuit (ω = K·γ), K_mc of camouflage (ω = K_mc·λ̇), K_v of Vicsek
    /// (ω = K_v·wrap(θ̄ − θ)), K of Cucker–Smale's ψ, K_w of MA-WFI (ω = K_w·a₁). `None` in a
    /// file means the kind's default; a resolved scenario always has it.
    pub gain: Option<f64>,
    /// Vicsek: interaction radius R (m).
    pub radius: f64,
    /// Vicsek: noise amplitude η (rad); the mean heading is perturbed by U(−η/2, η/2), seeded.
    pub noise: f64,
    /// Cucker–Smale: ψ(r) = K / (σ² + r²)^β.
    pub sigma: f64,
    pub beta: f64,
    /// Cucker–Smale: coupling λ in v̇ᵢ = (λ/N) Σⱼ ψ(rᵢⱼ)(vⱼ − vᵢ).
    pub coupling: f64,
}

impl Default for Controller {
    fn default() -> Self {
        Self {
            kind: ControllerKind::StmrPursuit,
            gain: None,
            radius: 1.0,
            noise: 0.0,
            sigma: 1.0,
            beta: 0.25,
            coupling: 1.0,
        }
    }
}

impl Controller {
    /// The gain in force (the kind's default when none was given).
    #[must_use]
    pub fn gain(&self) -> f64 {
        self.gain.unwrap_or_else(|| self.kind.default_gain())
    }

    /// Validate; `at` names the fields (gain, radius, noise, sigma, beta, coupling) in errors.
    fn check(&self, at: [&'static str; 6]) -> Result<(), Invalid> {
        let [gain, radius, noise, sigma, beta, coupling] = at;
        let g = self.gain();
        if !g.is_finite() {
            return Err(Invalid::new(gain, format!("must be finite, got {g}")));
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(Invalid::new(radius, format!("must be a finite number > 0, got {}", self.radius)));
        }
        if !(self.noise.is_finite() && self.noise >= 0.0) {
            return Err(Invalid::new(noise, format!("must be finite and ≥ 0, got {}", self.noise)));
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(Invalid::new(sigma, format!("must be a finite number > 0, got {}", self.sigma)));
        }
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return Err(Invalid::new(beta, format!("must be finite and ≥ 0, got {}", self.beta)));
        }
        if !self.coupling.is_finite() {
            return Err(Invalid::new(coupling, format!("must be finite, got {}", self.coupling)));
        }
        Ok(())
    }
}

/// Declares [`ControllerKind`] from one list: for each kind its variant, its name in scenario
/// files (and on the wire, by position: append new kinds at the end), its default gain and its
/// label in figures. The laws themselves live in `stmr-agent` (`agent/src/controllers/`).
macro_rules! controller_kinds {
    ($($(#[$doc:meta])* $variant:ident = $name:literal, gain $gain:literal, label $label:literal;)+) => {
        /// Which control law an agent runs (`controller.kind`).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
        pub enum ControllerKind {
            $($(#[$doc])* #[serde(rename = $name)] $variant,)+
        }

        impl ControllerKind {
            /// Every kind, in declaration order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// The kind's name in scenario files (`controller.kind = "…"`).
            #[must_use]
            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$variant => $name,)+
                }
            }

            /// The gain in force when a scenario gives none.
            #[must_use]
            pub fn default_gain(self) -> f64 {
                match self {
                    $(Self::$variant => $gain,)+
                }
            }

            /// How the kind is named in figures and claims.
            #[must_use]
            pub fn label(self) -> &'static str {
                match self {
                    $(Self::$variant => $label,)+
                }
            }
        }
    };
}

// One line per controller. Default gains: K = 0.1 (the paper's simulation); K_mc = 10 (the line
// of sight to a target 1–2 m away at 0.1 m/s settles within ~2 s); K_v = 1 /s; K = 1 (ψ);
// K_w = 40 (a₁ scales with the fraction of the ring that sees a neighbour, a few tens of percent
// in a formation).
controller_kinds! {
    /// ω = K·γ_target (paper Eq. 4).
    StmrPursuit = "stmr-pursuit", gain 0.1, label "STMR";
    /// Motion camouflage: ω = K_mc·λ̇ to the tracked target.
    StmrCamouflage = "stmr-camouflage", gain 10.0, label "STMR camouflage";
    /// Heading alignment with the circular mean heading of neighbours within R (self included).
    Vicsek = "vicsek", gain 1.0, label "Vicsek";
    /// Velocity alignment weighted by ψ(r) over every other agent; variable speed.
    CuckerSmale = "cucker-smale", gain 1.0, label "Cucker–Smale";
    /// Wide-field integration of the whole flow ring: ω = K_w·a₁, a₁ = (Δγ/π) Σₖ Q̇ₖ cos γₖ.
    MaWfi = "ma-wfi", gain 40.0, label "MA-WFI";
    /// Non-reactive: keeps its velocity.
    None = "none", gain 0.0, label "non-reactive";
}

/// A different controller for some agents (e.g. one controlled agent in a formation of
/// non-reactive ones).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Override {
    /// Agent ids this applies to.
    pub agents: Vec<u32>,
    pub controller: Controller,
}

/// Average-dwell-time gate (paper Eqs. 15–16, and the unnumbered N̄_a bound after them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Dwell {
    /// `false` switches instantly (the paper's "without dwell time").
    pub enabled: bool,
    /// Chatter bound N₀ ≥ 1.
    pub n0: f64,
    /// μ(k) ≥ 1, λ > 0 and ε ∈ (0, λ) give N̄_a = ln μ / (λ − ε).
    pub mu: f64,
    pub lambda: f64,
    pub epsilon: f64,
    /// Explicit N_a (s), overriding the bound (the Turtlebot runs used 1.5 s).
    pub na: Option<f64>,
}

impl Default for Dwell {
    fn default() -> Self {
        Self { enabled: true, n0: 1.0, mu: 10.0, lambda: 1.0, epsilon: 0.3, na: None }
    }
}

impl Dwell {
    /// N̄_a = ln μ(k) / (λ − ε) (s).
    #[must_use]
    pub fn bound(&self) -> f64 {
        self.mu.ln() / (self.lambda - self.epsilon)
    }

    /// The average dwell time N_a in force (s).
    #[must_use]
    pub fn average_dwell_time(&self) -> f64 {
        self.na.unwrap_or_else(|| self.bound())
    }
}

/// Panorama rendering and flow model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Render {
    pub model: RenderModel,
    /// P, pixels of the 1-D ring (disc model).
    pub pixels: u32,
    /// ρ (m), radius of every neighbour's disc (disc model).
    pub radius: f64,
    pub flow: FlowForm,
}

impl Default for Render {
    fn default() -> Self {
        Self { model: RenderModel::Disc, pixels: 360, radius: 0.10, flow: FlowForm::Physical }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RenderModel {
    /// Each neighbour is one bearing at its centre; no occlusion (the paper's idealised case).
    Point,
    /// Neighbours are discs of radius ρ on a ring of P pixels, nearest wins.
    Disc,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlowForm {
    /// Angular velocity of the imaged point relative to the body (SPEC §5; default).
    Physical,
    /// The paper's Eq. 2 as printed, for comparison: −θ̇_a − μθ̇_b + μ{Δẋ sin γ − Δẏ cos γ}
    /// with the body azimuth γ beside world-frame velocities, and the target's whole turn rate θ̇_b.
    Printed,
    /// Measured, as on the robots: a grayscale line image rendered per agent at the camera's
    /// rate (`[camera]`) and flow computed from consecutive images by an image method. Where a
    /// flow must still be computed from poses (a tracked target hidden behind another), it is
    /// the physical form's.
    Image,
}

/// The image method of `render.flow = "image"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FlowAlgorithm {
    /// Gunnar Farnebäck's polynomial expansion (what the paper's robots ran, through OpenCV).
    Farneback,
    /// Pyramidal Lucas–Kanade, with a Gaussian window of σ = window / 4.
    LucasKanade,
}

/// The camera of `render.flow = "image"`. The defaults are the paper's robots': a Picam360
/// line of 640 pixels at 20 fps against white, low-texture walls, and `opencv_apps`'
/// Farnebäck settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// P, pixels of the panoramic line (replaces `render.pixels`).
    pub pixels: u32,
    /// Frame rate (Hz), at most 1/dt when the camera is used: a frame is taken at the first
    /// tick of each frame period and the flow it gives is held until the next.
    pub rate: f64,
    /// Rays per pixel (pixel-area antialiasing).
    pub oversample: u32,
    /// Gaussian blur σ (pixels) of the optics; 0: none.
    pub blur: f64,
    /// Sensor noise σ (intensity, 0…1 scale); 0: none.
    pub noise: f64,
    /// Intensity of the walls (0…1).
    pub wall: f64,
    /// Amplitude of the walls' seeded texture (0: blank walls).
    pub texture: f64,
    /// How much darker than the walls every robot is.
    pub contrast: f64,
    /// Amplitude of the stripes painted around each robot's body (what lets flow be measured
    /// inside its image, not only at its edges).
    pub stripes: f64,
    pub algorithm: FlowAlgorithm,
    /// Window (pixels): Farnebäck's box window; Lucas–Kanade's Gaussian has σ = window / 4.
    pub window: u32,
    /// Extra pyramid levels, each half the previous.
    pub levels: u32,
    /// Iterations per pyramid level.
    pub iterations: u32,
    /// Farnebäck's polynomial neighbourhood half-width (pixels) and its Gaussian σ.
    pub poly_n: u32,
    pub poly_sigma: f64,
    /// Remove the agent's own turn from the measured flow (add θ̇ₐ from its odometry) before the
    /// STMD; off by default, as the analytic flow keeps it too.
    pub derotate: bool,
    /// Seed of the noise and wall streams; `None` means the scenario seed.
    pub seed: Option<u64>,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            pixels: 640,
            rate: 20.0,
            oversample: 4,
            blur: 1.0,
            noise: 0.01,
            wall: 0.9,
            texture: 0.02,
            contrast: 0.6,
            stripes: 0.1,
            algorithm: FlowAlgorithm::Farneback,
            window: 15,
            levels: 3,
            iterations: 3,
            poly_n: 5,
            poly_sigma: 1.2,
            derotate: false,
            seed: None,
        }
    }
}

/// Robot limits; commands are saturated to |v| ≤ v_max, |ω| ≤ ω_max.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    pub v_max: f64,
    pub omega_max: f64,
}

impl Default for Limits {
    /// Turtlebot3 Burger.
    fn default() -> Self {
        Self { v_max: 0.22, omega_max: 2.84 }
    }
}

impl Limits {
    /// The command (v, ω) saturated at these limits: each component clamped to [−max, max].
    ///
    /// A component that is not finite (NaN or ±∞) becomes 0: a speed that is not a number never
    /// drives a robot, a turn rate that is not a number never turns it. Infinity counts as
    /// garbage rather than as "as fast as allowed": it only arises from an overflow or a division
    /// by zero upstream, whose sign is no more trustworthy than its magnitude. Finite values are
    /// clamped exactly (`f64::clamp`), so their results are bit-identical to a plain clamp.
    #[must_use]
    pub fn saturate(&self, v: f64, omega: f64) -> (f64, f64) {
        let clamp = |x: f64, m: f64| if x.is_finite() { x.clamp(-m, m) } else { 0.0 };
        (clamp(v, self.v_max), clamp(omega, self.omega_max))
    }

    /// Could an agent of this run have sent (v, ω)? Agents saturate their own commands to these
    /// limits, so anything beyond them (by more than rounding) or not finite is no agent's.
    #[must_use]
    pub fn within(&self, v: f64, omega: f64) -> bool {
        const TOLERANCE: f64 = 1e-9;
        let ok = |x: f64, m: f64| x.is_finite() && x.abs() <= m * (1.0 + TOLERANCE) + TOLERANCE;
        ok(v, self.v_max) && ok(omega, self.omega_max)
    }
}

/// Imperfect perception, as on a real robot: every agent perceives the poses of `latency`
/// seconds ago (rounded to whole ticks), each neighbour's position and heading perturbed by
/// independent Gaussian noise. The noise stream is seeded per agent from `seed` (default: the
/// scenario seed), so a run stays reproducible. All zero (the default) is perfect perception.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sensing {
    /// σ (m) of the noise on each neighbour's perceived x and y.
    pub position_noise: f64,
    /// σ (rad) of the noise on each neighbour's perceived heading.
    pub heading_noise: f64,
    /// Perception delay (s).
    pub latency: f64,
    /// Seed of the noise streams; `None` means the scenario seed.
    pub seed: Option<u64>,
    /// Vision range (m): an agent perceives only the neighbours whose perceived centre is
    /// within it. `None`: unlimited.
    pub range: Option<f64>,
    /// What the world sends each agent: its neighbourhood (`near/<id>`) or every pose (`frame`).
    pub frames: Frames,
}

/// How an agent receives the poses it decides on. Either way it decides on the same poses: a
/// near frame holds exactly the neighbours its range keeps of the whole one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Frames {
    /// Near frames when a range is set and perception is perfect, the whole frame otherwise.
    #[default]
    Auto,
    /// Every pose to every agent, one message for all (`frame`).
    Full,
    /// Each agent its own neighbourhood (`near/<id>`): needs a range and perfect perception.
    Near,
}

impl Default for Sensing {
    fn default() -> Self {
        Self { position_noise: 0.0, heading_noise: 0.0, latency: 0.0, seed: None, range: None, frames: Frames::Auto }
    }
}

impl Sensing {
    /// The range of the near frames the agents receive (`near/<id>`), or `None` when each
    /// receives the whole frame.
    #[must_use]
    pub fn near_frames(&self) -> Option<f64> {
        match self.frames {
            Frames::Full => None,
            Frames::Auto | Frames::Near => self.range.filter(|_| self.is_perfect()),
        }
    }

    /// Whether perception is perfect (no noise, no delay).
    #[must_use]
    pub fn is_perfect(&self) -> bool {
        self.position_noise == 0.0 && self.heading_noise == 0.0 && self.latency == 0.0
    }
}

/// A scenario that could not be loaded: where and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ScenarioError {
    /// File name (or `--set` when an override is at fault).
    pub file: String,
    /// 1-based line in that file, when known.
    pub line: Option<usize>,
    /// Dotted field path, when known.
    pub field: Option<String>,
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if let Some(field) = &self.field {
            write!(f, ": field `{field}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// Largest number of steps a scenario may ask for.
pub const MAX_TICKS: u64 = 100_000_000;
/// Largest swarm a scenario may ask for. The metrics keep the instantaneous and the union
/// interaction graph as dense N × N weights (16·N² bytes: 1.6 GB at 10,000), so this is what a
/// machine of a few GB can hold; it is checked before anything is allocated.
pub const MAX_AGENTS: u32 = 10_000;

impl Scenario {
    /// Parse and validate a scenario from TOML text; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, ScenarioError> {
        Self::from_toml_with_overrides(text, source, &[])
    }

    /// Parse, apply `key=value` overrides (dotted keys, TOML values; bare words are strings),
    /// resolve defaults and validate.
    pub fn from_toml_with_overrides(text: &str, source: &str, overrides: &[String]) -> Result<Self, ScenarioError> {
        let mut scenario: Self = toml::from_str(text).map_err(|e| toml_error(text, source, &e))?;
        let mut overridden = Vec::new();
        if !overrides.is_empty() {
            let mut table: toml::Table = toml::from_str(text).map_err(|e| toml_error(text, source, &e))?;
            for o in overrides {
                overridden.push(apply_override(&mut table, o)?);
            }
            scenario = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| {
                // The message does not always name the field (a wrong type does not): then it is
                // the first override that cannot be applied on its own.
                let field = field_in_message(e.message()).or_else(|| {
                    let base: toml::Table = toml::from_str(text).ok()?;
                    overrides.iter().zip(&overridden).find_map(|(o, key)| {
                        let mut t = base.clone();
                        apply_override(&mut t, o).ok()?;
                        toml::Value::Table(t).try_into::<Self>().is_err().then(|| key.clone())
                    })
                });
                // The message names the leaf (`gian`): say the key as it was given (`controller.gian`).
                let field = field.map(|f| {
                    overridden.iter().find(|k| **k == f || k.ends_with(&format!(".{f}"))).cloned().unwrap_or(f)
                });
                let message = match &field {
                    Some(f) => format!("{} (in --set {f}=…)", plain(e.message())),
                    None => plain(e.message()),
                };
                ScenarioError { file: "--set".into(), line: None, field, message }
            })?;
        }
        if scenario.name.is_empty() {
            scenario.name = name_from_source(source);
        }
        let checked = scenario.check();
        scenario.resolve();
        if let Err(Invalid { field, reason: message }) = checked {
            let by_override = overridden.iter().any(|k| k == field || field.starts_with(&format!("{k}.")));
            return Err(if by_override {
                ScenarioError { file: "--set".into(), line: None, field: Some(field.into()), message }
            } else {
                ScenarioError {
                    file: source.into(),
                    line: line_of_field(text, field),
                    field: Some(field.into()),
                    message,
                }
            });
        }
        Ok(scenario)
    }

    /// Fill every defaulted value so the scenario states everything it runs with.
    pub fn resolve(&mut self) {
        for c in std::iter::once(&mut self.controller).chain(self.overrides.iter_mut().map(|o| &mut o.controller)) {
            if c.gain.is_none() {
                c.gain = Some(c.kind.default_gain());
            }
        }
        if self.dwell.na.is_none() {
            self.dwell.na = Some(self.dwell.bound());
        }
    }

    /// The controller of agent `id` (the last override naming it, else `controller`).
    #[must_use]
    pub fn controller_of(&self, id: u32) -> &Controller {
        self.overrides.iter().rev().find(|o| o.agents.contains(&id)).map_or(&self.controller, |o| &o.controller)
    }

    /// The perception delay in whole ticks: round(sensing.latency / dt).
    #[must_use]
    pub fn latency_ticks(&self) -> usize {
        // Validated: 0 ≤ latency ≤ 10 s and dt > 0; the result is capped far below usize::MAX.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let t = (self.sensing.latency / self.dt).round().min(1e6) as usize;
        t
    }

    /// Number of steps: round(duration / dt).
    #[must_use]
    pub fn ticks(&self) -> u64 {
        // Validated: finite, ≥ 0 and at most MAX_TICKS, so the cast is exact.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let t = (self.duration / self.dt).round() as u64;
        t
    }

    /// Semantic validation: `Err(Invalid::new(dotted field, reason))`.
    pub fn check(&self) -> Result<(), Invalid> {
        fn finite(field: &'static str, x: f64) -> Result<(), Invalid> {
            if x.is_finite() { Ok(()) } else { Err(Invalid::new(field, format!("must be finite, got {x}"))) }
        }
        if self.name.is_empty()
            || !self.name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.')
        {
            return Err(Invalid::new("name", format!("{:?} must be non-empty and use only [A-Za-z0-9._-]", self.name)));
        }
        if self.agents == 0 || self.agents > MAX_AGENTS {
            return Err(Invalid::new(
                "agents",
                format!(
                    "must be in 1..={MAX_AGENTS} (the interaction graphs of N agents take 16·N² bytes), got {}",
                    self.agents
                ),
            ));
        }
        positive("dt", self.dt)?;
        if self.dt > 60.0 {
            return Err(Invalid::new("dt", format!("must be at most 60 s, got {}", self.dt)));
        }
        if !(self.duration.is_finite() && self.duration >= 0.0) {
            return Err(Invalid::new("duration", format!("must be a finite number ≥ 0, got {}", self.duration)));
        }
        if self.duration / self.dt > MAX_TICKS as f64 {
            return Err(Invalid::new("duration", format!("duration / dt exceeds {MAX_TICKS} steps")));
        }
        positive("limits.v_max", self.limits.v_max)?;
        positive("limits.omega_max", self.limits.omega_max)?;
        finite("speed", self.speed)?;
        // The laws steer a unicycle that drives forwards: a negative speed is a sign error.
        if self.speed < 0.0 {
            return Err(Invalid::new("speed", format!("must be ≥ 0 m/s (agents drive forwards), got {}", self.speed)));
        }
        if self.speed.abs() > self.limits.v_max {
            return Err(Invalid::new(
                "speed",
                format!("|{}| exceeds limits.v_max = {}", self.speed, self.limits.v_max),
            ));
        }
        let i = &self.initial;
        finite("initial.center_x", i.center_x)?;
        finite("initial.center_y", i.center_y)?;
        finite("initial.theta", i.theta)?;
        if !(0.0..=PI).contains(&i.spread) {
            return Err(Invalid::new("initial.spread", format!("must be in [0, π] rad, got {}", i.spread)));
        }
        if i.spread != PI && i.headings != Headings::Spread {
            return Err(Invalid::new("initial.spread", "is only used with initial.headings = \"spread\""));
        }
        let d = i.min_separation;
        if !(d.is_finite() && d >= 0.0) {
            return Err(Invalid::new("initial.min_separation", format!("must be finite and ≥ 0, got {d}")));
        }
        match i.kind {
            InitialKind::Square => {
                positive("initial.side", i.side)?;
                // Random placement jams well before dense packing: at most 40 % of the square.
                let covered = f64::from(self.agents) * PI * d * d / 4.0;
                if covered > 0.4 * i.side * i.side {
                    return Err(Invalid::new(
                        "initial.min_separation",
                        format!(
                            "{d} m is too large for {} agents in a square of side {} m (discs of that diameter would cover {:.0} % of it; at most 40 % can be placed at random)",
                            self.agents,
                            i.side,
                            100.0 * covered / (i.side * i.side)
                        ),
                    ));
                }
            }
            InitialKind::Poses => {
                if i.poses.len() != self.agents as usize {
                    return Err(Invalid::new(
                        "initial.poses",
                        format!("has {} poses for {} agents", i.poses.len(), self.agents),
                    ));
                }
                if i.poses.iter().any(|p| !(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite())) {
                    return Err(Invalid::new("initial.poses", "every x, y, theta must be finite"));
                }
                if let Some(v) = i.poses.iter().filter_map(|p| p.v).find(|v| !(0.0..=self.limits.v_max).contains(v)) {
                    return Err(Invalid::new(
                        "initial.poses",
                        format!("a pose's v = {v} m/s is outside [0, limits.v_max = {}]", self.limits.v_max),
                    ));
                }
                for (a, p) in i.poses.iter().enumerate() {
                    if let Some(b) = i.poses[..a].iter().position(|q| (p.x - q.x).hypot(p.y - q.y) < d) {
                        return Err(Invalid::new(
                            "initial.poses",
                            format!("agents {b} and {a} start closer than initial.min_separation = {d} m"),
                        ));
                    }
                }
            }
        }
        self.controller.check([
            "controller.gain",
            "controller.radius",
            "controller.noise",
            "controller.sigma",
            "controller.beta",
            "controller.coupling",
        ])?;
        for o in &self.overrides {
            o.controller.check([
                "overrides.controller.gain",
                "overrides.controller.radius",
                "overrides.controller.noise",
                "overrides.controller.sigma",
                "overrides.controller.beta",
                "overrides.controller.coupling",
            ])?;
            if let Some(a) = o.agents.iter().find(|&&a| a >= self.agents) {
                return Err(Invalid::new("overrides.agents", format!("agent {a} is not one of 0..{}", self.agents)));
            }
        }
        let d = &self.dwell;
        if !(d.n0.is_finite() && d.n0 >= 1.0) {
            return Err(Invalid::new("dwell.n0", format!("must be ≥ 1, got {}", d.n0)));
        }
        if let Some(na) = d.na {
            positive("dwell.na", na)?;
        } else {
            if !(d.mu.is_finite() && d.mu > 1.0) {
                return Err(Invalid::new("dwell.mu", format!("must be > 1 (or give dwell.na), got {}", d.mu)));
            }
            positive("dwell.lambda", d.lambda)?;
            if !(d.epsilon.is_finite() && d.epsilon > 0.0 && d.epsilon < d.lambda) {
                return Err(Invalid::new(
                    "dwell.epsilon",
                    format!("must lie in (0, λ = {}), got {}", d.lambda, d.epsilon),
                ));
            }
        }
        let sn = &self.sensing;
        for (field, x) in [
            ("sensing.position_noise", sn.position_noise),
            ("sensing.heading_noise", sn.heading_noise),
            ("sensing.latency", sn.latency),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Invalid::new(field, format!("must be finite and ≥ 0, got {x}")));
            }
        }
        if sn.latency > 10.0 {
            return Err(Invalid::new("sensing.latency", format!("must be at most 10 s, got {}", sn.latency)));
        }
        if let Some(range) = sn.range
            && !(range.is_finite() && range > 0.0)
        {
            return Err(Invalid::new("sensing.range", format!("must be a finite number of metres > 0, got {range}")));
        }
        if sn.frames == Frames::Near {
            if sn.range.is_none() {
                return Err(Invalid::new("sensing.frames", "\"near\" needs a vision range (sensing.range)"));
            }
            if !sn.is_perfect() {
                return Err(Invalid::new(
                    "sensing.frames",
                    "\"near\" needs perfect perception: noise and latency are drawn over the whole frame",
                ));
            }
        }
        let r = &self.render;
        if !(8..=65_536).contains(&r.pixels) {
            return Err(Invalid::new("render.pixels", format!("must be in 8..=65536, got {}", r.pixels)));
        }
        if r.model == RenderModel::Disc {
            positive("render.radius", r.radius)?;
        } else if !(r.radius.is_finite() && r.radius >= 0.0) {
            return Err(Invalid::new("render.radius", format!("must be finite and ≥ 0, got {}", r.radius)));
        }
        if r.flow == FlowForm::Image && r.model != RenderModel::Disc {
            return Err(Invalid::new("render.flow", "\"image\" needs render.model = \"disc\": a camera sees bodies"));
        }
        self.check_contact()?;
        self.check_camera()
    }

    fn check_contact(&self) -> Result<(), Invalid> {
        let c = &self.contact;
        if let Some(r) = c.radius {
            positive("contact.radius", r)?;
        }
        for (field, x) in [("contact.arena_width", c.arena_width), ("contact.arena_height", c.arena_height)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Invalid::new(field, format!("must be finite and ≥ 0 (0: no walls), got {x}")));
            }
        }
        if (c.arena_width > 0.0) != (c.arena_height > 0.0) {
            return Err(Invalid::new("contact.arena_width", "give both the arena's width and height, or neither"));
        }
        let radius = c.radius.unwrap_or(self.render.radius);
        if c.enabled && (radius.is_nan() || radius <= 0.0) {
            return Err(Invalid::new(
                "contact.radius",
                "contact needs a body: give contact.radius or render.radius > 0",
            ));
        }
        let i = &self.initial;
        let inside = c.arena_width - 2.0 * radius >= i.side && c.arena_height - 2.0 * radius >= i.side;
        if c.enabled && c.arena_width > 0.0 && i.kind == InitialKind::Square && !inside {
            return Err(Invalid::new(
                "contact.arena_width",
                format!(
                    "the initial square (side {} m) with the bodies (radius {radius} m) must fit inside the {} × {} m arena",
                    i.side, c.arena_width, c.arena_height
                ),
            ));
        }
        Ok(())
    }

    /// What a valid scenario does that the paper's guarantees do not cover, one sentence each:
    /// an explicit `dwell.na` below Eq. 16's N̄ₐ = ln μ / (λ − ε).
    #[must_use]
    pub fn cautions(&self) -> Vec<String> {
        let d = &self.dwell;
        let bound_defined = d.mu > 1.0 && d.lambda > d.epsilon && d.epsilon > 0.0;
        match d.na {
            Some(na) if d.enabled && bound_defined && na < d.bound() => vec![format!(
                "dwell.na = {na} s is below Eq. 16's bound N̄ₐ = ln μ / (λ − ε) = {:.3} s (μ = {}, λ = {}, ε = {}): \
                 the paper's stability guarantee does not cover this run",
                d.bound(),
                d.mu,
                d.lambda,
                d.epsilon
            )],
            _ => Vec::new(),
        }
    }

    /// The contact model's disc radius (m): `contact.radius`, else `render.radius`.
    #[must_use]
    pub fn contact_radius(&self) -> f64 {
        self.contact.radius.unwrap_or(self.render.radius)
    }

    fn check_camera(&self) -> Result<(), Invalid> {
        let c = &self.camera;
        if !(16..=65_536).contains(&c.pixels) {
            return Err(Invalid::new("camera.pixels", format!("must be in 16..=65536, got {}", c.pixels)));
        }
        positive("camera.rate", c.rate)?;
        // Only a camera in use has to keep up with the ticks (the defaults' 20 Hz does not fit a
        // scenario of dt = 0.1 s that never looks through it).
        if self.render.flow == FlowForm::Image && c.rate * self.dt > 1.0 + 1e-9 {
            return Err(Invalid::new(
                "camera.rate",
                format!("must be at most 1/dt = {} Hz (a frame is taken at a tick), got {}", 1.0 / self.dt, c.rate),
            ));
        }
        if !(1..=64).contains(&c.oversample) {
            return Err(Invalid::new("camera.oversample", format!("must be in 1..=64, got {}", c.oversample)));
        }
        for (field, x) in [("camera.blur", c.blur), ("camera.noise", c.noise), ("camera.texture", c.texture)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Invalid::new(field, format!("must be finite and ≥ 0, got {x}")));
            }
        }
        if c.blur > f64::from(c.pixels) / 6.0 {
            return Err(Invalid::new("camera.blur", format!("must be at most pixels / 6, got {}", c.blur)));
        }
        for (field, x) in [("camera.wall", c.wall), ("camera.contrast", c.contrast), ("camera.stripes", c.stripes)] {
            if !(x.is_finite() && (-1.0..=1.0).contains(&x)) {
                return Err(Invalid::new(field, format!("must be in [-1, 1], got {x}")));
            }
        }
        if !(1..=c.pixels / 2).contains(&c.window) {
            return Err(Invalid::new("camera.window", format!("must be in 1..={}, got {}", c.pixels / 2, c.window)));
        }
        if c.levels > 8 {
            return Err(Invalid::new("camera.levels", format!("must be at most 8, got {}", c.levels)));
        }
        if !(1..=100).contains(&c.iterations) {
            return Err(Invalid::new("camera.iterations", format!("must be in 1..=100, got {}", c.iterations)));
        }
        if !(1..=16).contains(&c.poly_n) {
            return Err(Invalid::new("camera.poly_n", format!("must be in 1..=16, got {}", c.poly_n)));
        }
        positive("camera.poly_sigma", c.poly_sigma)?;
        Ok(())
    }
}

fn positive(field: &'static str, x: f64) -> Result<(), Invalid> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(Invalid::new(field, format!("must be a finite number > 0, got {x}")))
    }
}

/// Turn a toml error into one that names file, line and field.
pub(crate) fn toml_error(text: &str, source: &str, e: &toml::de::Error) -> ScenarioError {
    let spans = Spans::of(text);
    let offset = e.span().map(|s| s.start);
    let line = offset.map(|o| spans.line_of_offset(o));
    let mut field = field_in_message(e.message());
    if let Some(o) = offset {
        let (table, key) = spans.table_and_key_at(o);
        field = match (field, key) {
            // "unknown field `x`" / "missing field `x`": qualify with the table at the error.
            (Some(f), _) => Some(join(&table, &f)),
            (None, Some(k)) => Some(join(&table, &k)),
            (None, None) => (!table.is_empty()).then_some(table),
        };
    }
    let message = plain(e.message());
    ScenarioError { file: source.into(), line, field, message }
}

fn join(table: &str, key: &str) -> String {
    if table.is_empty() || key.starts_with(&format!("{table}.")) { key.to_owned() } else { format!("{table}.{key}") }
}

/// A serde message in a user's words: Rust's type names become what a file should hold.
fn plain(msg: &str) -> String {
    const WORDS: [(&str, &str); 9] = [
        ("expected u32", "expected a whole number ≥ 0"),
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected usize", "expected a whole number ≥ 0"),
        ("expected u8", "expected a whole number from 0 to 255"),
        ("expected i64", "expected a whole number"),
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected a boolean", "expected true or false"),
        ("expected a sequence", "expected a list [ … ]"),
    ];
    let mut out = msg.trim().to_owned();
    for (rust, words) in WORDS {
        out = out.replace(rust, words);
    }
    out
}

/// The `x` of a serde message such as "unknown field `x`, expected …".
fn field_in_message(msg: &str) -> Option<String> {
    let start = msg.find("field `")? + "field `".len();
    let len = msg[start..].find('`')?;
    Some(msg[start..start + len].to_owned())
}

/// 1-based line where dotted `field` is defined (or its table, or its nearest parent).
pub(crate) fn line_of_field(text: &str, field: &str) -> Option<usize> {
    Spans::of(text).line_of(field, None)
}

/// Apply one `a.b.c=value` override to the table; returns the dotted key.
fn apply_override(table: &mut toml::Table, o: &str) -> Result<String, ScenarioError> {
    let bad = |message: String| ScenarioError { file: "--set".into(), line: None, field: None, message };
    let (key, raw) = o.split_once('=').ok_or_else(|| bad(format!("{o:?} is not key=value")))?;
    let key = key.trim();
    let raw = raw.trim();
    let path: Vec<&str> = key.split('.').collect();
    if path.iter().any(|p| p.is_empty()) {
        return Err(bad(format!("{key:?} is not a dotted key")));
    }
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(raw.to_owned())),
        Err(_) => toml::Value::String(raw.to_owned()),
    };
    let mut cur = table;
    for (i, part) in path.iter().enumerate() {
        if i + 1 == path.len() {
            cur.insert((*part).to_owned(), value);
            break;
        }
        let entry = cur.entry((*part).to_owned()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(bad(format!("{key:?}: `{part}` is not a table"))),
        };
    }
    Ok(key.to_owned())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) const MINIMAL: &str = "name = \"minimal\"\nagents = 3\ndt = 0.05\nduration = 1.0\nspeed = 0.1\n";

    #[test]
    fn an_explicit_dwell_time_below_eq_16s_bound_is_cautioned_not_refused() {
        let with = |dwell: &str| Scenario::from_toml_str(&format!("{MINIMAL}[dwell]\n{dwell}"), "c.toml").unwrap();
        // ln 10 / 0.7 = 3.29 s: 1.5 s is below it, 4 s is not.
        let below = with("na = 1.5").cautions();
        assert_eq!(below.len(), 1);
        assert!(below[0].contains("3.289") && below[0].contains("Eq. 16"), "{below:?}");
        assert!(with("na = 4.0").cautions().is_empty());
        assert!(with("").cautions().is_empty(), "the bound itself");
        assert!(with("na = 1.5\nenabled = false").cautions().is_empty(), "no gate, no guarantee to lose");
        // μ that puts the bound just under 1.5 s: ln 2.85 / 0.7 = 1.496 s.
        assert!(with("na = 1.5\nmu = 2.85").cautions().is_empty());
        assert_eq!(with("na = 1.5\nmu = 2.86").cautions().len(), 1, "ln 2.86 / 0.7 = 1.501 s");
    }

    #[test]
    fn within_accepts_every_saturated_command_and_nothing_beyond_the_limits() {
        let l = Limits { v_max: 0.22, omega_max: 2.84 };
        for (v, w) in [(0.5, -3.0), (1e9, -1e9), (-0.22, 2.84), (0.1, 0.0), (f64::NAN, 1.0), (0.0, f64::INFINITY)] {
            let (sv, sw) = l.saturate(v, w);
            assert!(l.within(sv, sw), "saturate({v}, {w}) = ({sv}, {sw})");
        }
        assert!(!l.within(1e9, 0.0) && !l.within(0.0, -1e9) && !l.within(0.2201, 0.0) && !l.within(0.0, 2.841));
        assert!(!l.within(f64::NAN, 0.0) && !l.within(0.0, f64::NEG_INFINITY));
    }

    #[test]
    fn saturate_clamps_finite_commands_and_zeroes_non_finite_ones() {
        let l = Limits { v_max: 0.22, omega_max: 2.84 };
        // Finite: clamped componentwise, values inside the limits untouched (bit for bit).
        assert_eq!(l.saturate(0.5, -3.0), (0.22, -2.84));
        assert_eq!(l.saturate(1.0, -10.0), (0.22, -2.84));
        assert_eq!(l.saturate(-0.1, 1.0), (-0.1, 1.0));
        assert_eq!(l.saturate(-0.1, 0.2), (-0.1, 0.2));
        assert_eq!(l.saturate(-1e300, 1e-300), (-0.22, 1e-300));
        assert_eq!(l.saturate(0.22, -2.84), (0.22, -2.84));
        // Not finite: that component stops, the other is kept.
        assert_eq!(l.saturate(f64::NAN, 1.0), (0.0, 1.0));
        assert_eq!(l.saturate(0.1, f64::NAN), (0.1, 0.0));
        assert_eq!(l.saturate(f64::NAN, f64::NAN), (0.0, 0.0));
        assert_eq!(l.saturate(f64::INFINITY, f64::NAN), (0.0, 0.0));
        assert_eq!(l.saturate(f64::INFINITY, f64::NEG_INFINITY), (0.0, 0.0));
        assert_eq!(l.saturate(f64::NEG_INFINITY, f64::INFINITY), (0.0, 0.0));
        let (v, w) = l.saturate(-f64::NAN, f64::NAN);
        assert!(v == 0.0 && w == 0.0);
    }

    #[test]
    fn minimal_file_resolves_defaults() {
        let s = Scenario::from_toml_str(MINIMAL, "minimal.toml").unwrap();
        assert_eq!(s.agents, 3);
        assert_eq!(s.seed, 1);
        assert_eq!(s.ticks(), 20);
        assert_eq!(s.controller.gain, Some(0.1));
        let na = s.dwell.na.unwrap();
        assert!((na - 10f64.ln() / 0.7).abs() < 1e-15);
        assert!((na - 3.289).abs() < 1e-3);
    }

    #[test]
    fn image_flow_and_its_camera_parse_and_are_checked_by_field_and_line() {
        let text = format!(
            "{MINIMAL}\n[render]\nflow = \"image\"\n[camera]\npixels = 720\nrate = 10.0\nalgorithm = \"lucas-kanade\"\nderotate = true\n"
        );
        let s = Scenario::from_toml_str(&text, "cam.toml").unwrap();
        assert_eq!(s.render.flow, FlowForm::Image);
        let c = &s.camera;
        assert_eq!((c.pixels, c.rate, c.algorithm, c.derotate), (720, 10.0, FlowAlgorithm::LucasKanade, true));
        // The robots' defaults for what was not given.
        assert_eq!((c.window, c.levels, c.iterations, c.poly_n, c.poly_sigma), (15, 3, 3, 5, 1.2));
        // A camera faster than the ticks, named with its line.
        let fast = text.replace("rate = 10.0", "rate = 40.0");
        let e = Scenario::from_toml_str(&fast, "cam.toml").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("camera.rate"), "{e}");
        assert_eq!(e.line, Some(text.lines().position(|l| l.starts_with("rate")).unwrap() + 1), "{e}");
        assert!(e.message.contains("at most 1/dt = 20 Hz"), "{e}");
        // Unused, the camera need not keep up with the ticks.
        let analytic = fast.replace("flow = \"image\"", "flow = \"physical\"");
        assert_eq!(Scenario::from_toml_str(&analytic, "cam.toml").unwrap().camera.rate, 40.0);
        let slow_ticks = MINIMAL.replace("dt = 0.05", "dt = 0.1");
        assert_eq!(Scenario::from_toml_str(&slow_ticks, "slow.toml").unwrap().camera.rate, 20.0);
        let e = Scenario::from_toml_str(&text.replace("lucas-kanade", "horn-schunck"), "cam.toml").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("camera.algorithm"), "{e}");
        let e = Scenario::from_toml_with_overrides(&text, "cam.toml", &["camera.window=0".into()]).unwrap_err();
        assert_eq!((e.file.as_str(), e.field.as_deref()), ("--set", Some("camera.window")), "{e}");
        let e = Scenario::from_toml_with_overrides(&text, "cam.toml", &["render.model=point".into()]).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("render.flow"), "{e}");
        let e = Scenario::from_toml_str(&format!("{text}lens = 3\n"), "cam.toml").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("camera.lens"), "{e}");
    }

    #[test]
    fn unknown_key_names_file_line_and_field() {
        let text = format!("{MINIMAL}\n[dwell]\nenabled = true\nmuu = 3\n");
        let e = Scenario::from_toml_str(&text, "bad.toml").unwrap_err();
        assert_eq!(e.file, "bad.toml");
        assert_eq!(e.line, Some(9), "{e}");
        assert_eq!(e.field.as_deref(), Some("dwell.muu"), "{e}");
        assert!(e.to_string().starts_with("bad.toml:9: field `dwell.muu`"), "{e}");
    }

    #[test]
    fn wrong_type_names_the_field() {
        let text = MINIMAL.replace("dt = 0.05", "dt = \"fast\"");
        let e = Scenario::from_toml_str(&text, "bad.toml").unwrap_err();
        assert_eq!(e.line, Some(3), "{e}");
        assert_eq!(e.field.as_deref(), Some("dt"), "{e}");
    }

    #[test]
    fn invalid_value_names_the_field_and_its_line() {
        let text = format!("{MINIMAL}[dwell]\nlambda = 1.0\nepsilon = 2.0\n");
        let e = Scenario::from_toml_str(&text, "bad.toml").unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (Some(8), Some("dwell.epsilon")), "{e}");
        let text = MINIMAL.replace("agents = 3", "agents = 0");
        let e = Scenario::from_toml_str(&text, "bad.toml").unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (Some(2), Some("agents")), "{e}");
    }

    #[test]
    fn a_wrongly_typed_override_names_its_key() {
        let e = Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &["seed=2".to_owned(), "agents=five".to_owned()])
            .unwrap_err();
        assert_eq!((e.file.as_str(), e.field.as_deref()), ("--set", Some("agents")), "{e}");
        assert!(e.to_string().contains("agents"), "{e}");
        // In a user's words, not Rust's type names; the same in a file.
        assert!(e.to_string().contains("expected a whole number ≥ 0") && !e.to_string().contains("u32"), "{e}");
        let e = Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &["dt=abc".to_owned()]).unwrap_err();
        assert!(e.to_string().contains("expected a number") && !e.to_string().contains("f64"), "{e}");
        let e = Scenario::from_toml_str(&MINIMAL.replace("agents = 3", "agents = 2.5"), "m.toml").unwrap_err();
        assert!(e.to_string().contains("expected a whole number ≥ 0"), "{e}");
    }

    #[test]
    fn a_swarm_too_large_to_hold_is_refused_before_anything_is_allocated() {
        let at_limit = MINIMAL.replace("agents = 3", &format!("agents = {MAX_AGENTS}"));
        assert_eq!(Scenario::from_toml_str(&at_limit, "big.toml").unwrap().agents, MAX_AGENTS);
        let text = MINIMAL.replace("agents = 3", "agents = 100000");
        let e = Scenario::from_toml_str(&text, "huge.toml").unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (Some(2), Some("agents")), "{e}");
        assert!(e.to_string().contains("1..=10000"), "{e}");
        let e = Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &["agents=100000".to_owned()]).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("agents"), "{e}");
    }

    #[test]
    fn sensing_is_off_by_default_and_validated() {
        let s = Scenario::from_toml_str(MINIMAL, "m.toml").unwrap();
        assert!(s.sensing.is_perfect());
        assert_eq!(s.latency_ticks(), 0);
        let text = format!("{MINIMAL}[sensing]\nposition_noise = 0.02\nlatency = 0.12\n");
        let s = Scenario::from_toml_str(&text, "m.toml").unwrap();
        assert_eq!((s.sensing.position_noise, s.latency_ticks()), (0.02, 2));
        let text = format!("{MINIMAL}[sensing]\nheading_noise = -1.0\n");
        let e = Scenario::from_toml_str(&text, "bad.toml").unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (Some(7), Some("sensing.heading_noise")), "{e}");
        let e = Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &["sensing.latency=60.0".into()]).unwrap_err();
        assert_eq!((e.file.as_str(), e.field.as_deref()), ("--set", Some("sensing.latency")), "{e}");
        // A vision range: none by default, metres > 0 when given.
        assert_eq!(Scenario::from_toml_str(MINIMAL, "m.toml").unwrap().sensing.range, None);
        let s = Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &["sensing.range=2.5".into()]).unwrap();
        assert_eq!(s.sensing.range, Some(2.5));
        for bad in ["0", "-1", "nan"] {
            let e =
                Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &[format!("sensing.range={bad}")]).unwrap_err();
            assert_eq!(e.field.as_deref(), Some("sensing.range"), "{e}");
        }
    }

    #[test]
    fn missing_field_is_named() {
        let text = MINIMAL.replace("agents = 3\n", "");
        let e = Scenario::from_toml_str(&text, "bad.toml").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("agents"), "{e}");
    }

    #[test]
    fn a_scenario_of_only_its_agents_takes_the_defaults_and_its_files_name() {
        let s = Scenario::from_toml_str("agents = 5\n", "some/dir/my swarm.toml").unwrap();
        let d = Scenario::from_toml_str(crate::builtin::find("default").unwrap().1, "default.toml").unwrap();
        assert_eq!((s.name.as_str(), s.agents, s.seed), ("my-swarm", 5, 1));
        assert_eq!((s.dt, s.duration, s.speed), (d.dt, d.duration, d.speed));
        // A name given wins.
        let s = Scenario::from_toml_str("name = \"x\"\nagents = 5\n", "y.toml").unwrap();
        assert_eq!(s.name, "x");
    }

    #[test]
    fn overrides_apply_and_are_blamed() {
        let s = Scenario::from_toml_with_overrides(
            MINIMAL,
            "m.toml",
            &["agents=7".into(), "render.model=point".into(), "dwell.enabled=false".into()],
        )
        .unwrap();
        assert_eq!(s.agents, 7);
        assert_eq!(s.render.model, RenderModel::Point);
        assert!(!s.dwell.enabled);
        let e = Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &["dt=-1".into()]).unwrap_err();
        assert_eq!((e.file.as_str(), e.field.as_deref()), ("--set", Some("dt")), "{e}");
        let e = Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &["nope=1".into()]).unwrap_err();
        assert_eq!(e.file, "--set", "{e}");
        assert!(Scenario::from_toml_with_overrides(MINIMAL, "m.toml", &["agents".into()]).is_err());
    }

    #[test]
    fn overrides_pick_per_agent_controllers() {
        let text = format!(
            "{MINIMAL}[controller]\nkind = \"none\"\n[[overrides]]\nagents = [0]\n[overrides.controller]\nkind = \"ma-wfi\"\n"
        );
        let s = Scenario::from_toml_str(&text, "o.toml").unwrap();
        assert_eq!(s.controller_of(0).kind, ControllerKind::MaWfi);
        assert_eq!(s.controller_of(0).gain, Some(40.0));
        assert_eq!(s.controller_of(1).kind, ControllerKind::None);
        let bad = text.replace("agents = [0]", "agents = [3]");
        let e = Scenario::from_toml_str(&bad, "o.toml").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("overrides.agents"), "{e}");
    }

    #[test]
    fn controller_kinds_are_named_as_in_files_and_unknown_ones_are_listed() {
        for &kind in ControllerKind::ALL {
            let text = format!("{MINIMAL}[controller]\nkind = \"{}\"\n", kind.name());
            let s = Scenario::from_toml_str(&text, "k.toml").unwrap();
            assert_eq!(s.controller.kind, kind);
            assert_eq!(s.controller.gain, Some(kind.default_gain()));
        }
        let text = format!("{MINIMAL}[controller]\nkind = \"no-such-controller\"\n");
        let e = Scenario::from_toml_str(&text, "k.toml").unwrap_err();
        assert_eq!((e.file.as_str(), e.line, e.field.as_deref()), ("k.toml", Some(7), Some("controller.kind")), "{e}");
        for &kind in ControllerKind::ALL {
            assert!(e.message.contains(&format!("`{}`", kind.name())), "{e}");
        }
    }

    #[test]
    fn explicit_poses_must_match_agent_count() {
        let text = format!("{MINIMAL}[initial]\nkind = \"poses\"\nposes = [{{ x = 0.0, y = 0.0, theta = 0.0 }}]\n");
        let e = Scenario::from_toml_str(&text, "p.toml").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("initial.poses"), "{e}");
        assert_eq!(e.line, Some(8), "{e}");
    }

    #[test]
    fn a_heading_spread_is_checked_and_needs_spread_headings() {
        let ok = format!("{MINIMAL}[initial]\nheadings = \"spread\"\nspread = 0.25\n");
        assert_eq!(Scenario::from_toml_str(&ok, "s.toml").unwrap().initial.spread, 0.25);
        for (extra, why) in [
            ("[initial]\nheadings = \"spread\"\nspread = 3.5\n", "in [0, π]"),
            ("[initial]\nheadings = \"spread\"\nspread = -0.1\n", "in [0, π]"),
            ("[initial]\nspread = 0.5\n", "only used with"),
        ] {
            let e = Scenario::from_toml_str(&format!("{MINIMAL}{extra}"), "s.toml").unwrap_err();
            assert_eq!(e.field.as_deref(), Some("initial.spread"), "{e}");
            assert!(e.to_string().contains(why), "{e}");
        }
        // As a sweep sets it.
        let s = Scenario::from_toml_with_overrides(
            MINIMAL,
            "s.toml",
            &["initial.headings=spread".into(), "initial.spread=1".into()],
        )
        .unwrap();
        assert_eq!((s.initial.headings, s.initial.spread), (Headings::Spread, 1.0));
    }

    #[test]
    fn the_monitors_edge_weights_default_to_coupling_and_are_named_as_in_files() {
        use stmr_proto::EdgeWeight;
        assert_eq!(Scenario::from_toml_str(MINIMAL, "w.toml").unwrap().monitor.weights, EdgeWeight::Coupling);
        for w in EdgeWeight::ALL {
            let text = format!("{MINIMAL}[monitor]\nweights = \"{w}\"\n");
            assert_eq!(Scenario::from_toml_str(&text, "w.toml").unwrap().monitor.weights, w);
            let set = Scenario::from_toml_with_overrides(MINIMAL, "w.toml", &[format!("monitor.weights={w}")]);
            assert_eq!(set.unwrap().monitor.weights, w);
        }
        let e =
            Scenario::from_toml_str(&format!("{MINIMAL}[monitor]\nweights = \"strength\"\n"), "w.toml").unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (Some(7), Some("monitor.weights")), "{e}");
        assert!(e.message.contains("`coupling`") && e.message.contains("`feedback`"), "{e}");
        // It travels with the scenario: a run's reports recompute the graphs it was run with.
        let text = format!("{MINIMAL}[monitor]\nweights = \"feedback\"\n");
        let s = Scenario::from_toml_str(&text, "w.toml").unwrap();
        let back: Scenario = stmr_proto::decode(&stmr_proto::encode(&s).unwrap()).unwrap();
        assert_eq!(back.monitor.weights, EdgeWeight::Feedback);
    }
}
