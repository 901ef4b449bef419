//! The settings file (`--config`, TOML): solver, material and scenario keys as in [`SimConfig`],
//! a `[render]` table ([`RenderSettings`], with `[render.camera]`), the scene `preset` and the
//! `[randomize]` ranges it draws from when random ([`RandomizeConfig`]). Unknown keys are refused.

use crate::render::RenderSettings;
use crate::sim::SimConfig;
use crate::{Error, Result};
use randomize::RandomizeConfig;
use serde::{Deserialize, Serialize};

pub mod randomize;

/// Which scenes a dataset holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The reference's scene: one cloth, one corner, one camera, one look.
    #[default]
    Paper,
    /// Every push, material, look and camera drawn from the `[randomize]` ranges.
    Random,
}

impl Preset {
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Random => "random",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Config {
    #[serde(flatten)]
    pub sim: SimConfig,
    pub render: RenderSettings,
    /// Which scenes: the paper's, or randomised from `randomize`.
    pub preset: Preset,
    /// Pushes that crumple each cloth in turn, each settling before the next (1..=[`MAX_PUSHES`]).
    /// The first is the preset's; the later ones are drawn from `randomize`'s push ranges (any
    /// corner, an edge point or an interior point) and press the material where it now lies.
    pub pushes: u32,
    pub randomize: RandomizeConfig,
}

/// Most pushes one cloth may be crumpled by.
pub const MAX_PUSHES: u32 = 4;

impl Default for Config {
    fn default() -> Self {
        Self {
            sim: SimConfig::default(),
            render: RenderSettings::default(),
            preset: Preset::default(),
            pushes: 1,
            randomize: RandomizeConfig::default(),
        }
    }
}

impl Config {
    pub fn from_toml(text: &str, origin: &str) -> Result<Self> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| Error::Config(format!("{origin}: {}", e.message())))?;
        fn section<T: serde::de::DeserializeOwned + Default>(
            table: &mut toml::Table,
            key: &str,
            origin: &str,
        ) -> Result<T> {
            match table.remove(key) {
                Some(v) => v
                    .try_into()
                    .map_err(|e: toml::de::Error| Error::Config(format!("{origin}: [{key}]: {}", e.message()))),
                None => Ok(T::default()),
            }
        }
        let render = section(&mut table, "render", origin)?;
        let randomize = section(&mut table, "randomize", origin)?;
        // A top-level key of its own; `hint` says what it takes.
        fn key<T: serde::de::DeserializeOwned>(
            table: &mut toml::Table,
            key: &str,
            origin: &str,
            hint: &str,
        ) -> Result<Option<T>> {
            table
                .remove(key)
                .map(|v| {
                    v.try_into().map_err(|e: toml::de::Error| {
                        Error::Config(format!("{origin}: {key}: {} ({hint})", e.message()))
                    })
                })
                .transpose()
        }
        let preset = key(&mut table, "preset", origin, "paper or random")?.unwrap_or_default();
        let pushes = key(&mut table, "pushes", origin, &format!("a whole number, 1 to {MAX_PUSHES}"))?.unwrap_or(1);
        let sim: SimConfig =
            table.try_into().map_err(|e: toml::de::Error| Error::Config(format!("{origin}: {}", e.message())))?;
        let cfg = Self { sim, render, preset, pushes, randomize };
        cfg.validate()?;
        Ok(cfg)
    }

    /// The inverse of serialising a `Config` to JSON (as a manifest records it).
    pub fn from_json(value: &serde_json::Value) -> Result<Self> {
        let bad = |e: serde_json::Error| Error::Config(format!("recorded config: {e}"));
        let mut map =
            value.as_object().cloned().ok_or_else(|| Error::Config("recorded config is not an object".into()))?;
        // Recorded before these keys existed: the simulator then kept one substep length and did
        // not relax, so the samples re-simulate with the settings they were made with.
        if !map.contains_key("settle_dt") {
            let dt = map.get("dt").cloned().unwrap_or_else(|| serde_json::json!(crate::sim::SimConfig::default().dt));
            map.insert("settle_dt".into(), dt);
        }
        map.entry("relax_iterations").or_insert(serde_json::json!(0));
        // Recorded when every push ran at `dt` with `iterations` sweeps.
        for (key, like) in [("later_push_dt", "dt"), ("later_push_iterations", "iterations")] {
            if !map.contains_key(key) {
                let v = map.get(like).cloned().unwrap_or_else(|| {
                    serde_json::to_value(crate::sim::SimConfig::default()).expect("serialises")[like].clone()
                });
                map.insert(key.into(), v);
            }
        }
        // Recorded when the layers were pushed apart alike throughout.
        if !map.contains_key("settle_relaxation") {
            let r = map
                .get("relaxation")
                .cloned()
                .unwrap_or_else(|| serde_json::json!(crate::sim::SimConfig::default().relaxation));
            map.insert("settle_relaxation".into(), r);
        }
        // Recorded when the hash grid was rebuilt on every layer pass (its cells were narrower then,
        // 4.5 mm against 5.25: this is the closest the solver comes to what it was).
        map.entry("layer_grid_interval").or_insert(serde_json::json!(1));
        let render = map.remove("render").map(serde_json::from_value).transpose().map_err(bad)?.unwrap_or_default();
        // Recorded before presets: every sample was the paper's.
        let preset = map.remove("preset").map(serde_json::from_value).transpose().map_err(bad)?.unwrap_or_default();
        let randomize =
            map.remove("randomize").map(serde_json::from_value).transpose().map_err(bad)?.unwrap_or_default();
        // Recorded before crumpling by several pushes: one push.
        let pushes = map.remove("pushes").map(serde_json::from_value).transpose().map_err(bad)?.unwrap_or(1);
        let sim = serde_json::from_value(serde_json::Value::Object(map)).map_err(bad)?;
        let cfg = Self { sim, render, preset, pushes, randomize };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Chooses the scenes (the config's own preset when `None`) and the shading: the one given, or
    /// the preset's default (random scenes shade smooth; the paper's keeps the config's).
    pub fn choose_scenes(&mut self, preset: Option<Preset>, shading: Option<crate::render::Shading>) {
        if let Some(p) = preset {
            self.preset = p;
        }
        self.render.shading = shading.unwrap_or(if self.preset == Preset::Random {
            crate::render::Shading::Smooth
        } else {
            self.render.shading
        });
    }

    pub fn load(path: Option<&std::path::Path>) -> Result<Self> {
        match path {
            None => Ok(Self::default()),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
                Self::from_toml(&text, &p.display().to_string())
            }
        }
    }

    pub fn validate(&self) -> Result<()> {
        self.sim.validate()?;
        self.render.validate()?;
        self.randomize.validate()?;
        if !(1..=MAX_PUSHES).contains(&self.pushes) {
            return Err(Error::Config(format!(
                "pushes = {}: a cloth is crumpled by 1 to {MAX_PUSHES} pushes",
                self.pushes
            )));
        }
        if self.preset == Preset::Paper {
            let side = self.sim.material.size[0].max(self.sim.material.size[1]);
            randomize::check_view_width("render.camera.view_width", self.render.camera.view_width, side)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_default_config_is_the_built_in_default() {
        let cfg = Config::from_toml(include_str!("../../assets/default.toml"), "default.toml").unwrap();
        assert_eq!(cfg, Config::default());
    }

    #[test]
    fn json_round_trip() {
        let cfg = Config::default();
        assert_eq!(Config::from_json(&serde_json::to_value(&cfg).unwrap()).unwrap(), cfg);
    }

    /// A manifest written before `settle_dt`, `relax_iterations`, `layer_grid_interval`,
    /// `settle_relaxation` and the later pushes' keys existed loads with the solver settings of its time: one substep length,
    /// no relaxation, the grid rebuilt on every layer pass, one layer relaxation throughout, every push alike. (Not the same bits as then: the hash cells and the effector
    /// contact have changed since.) Recorded values are kept.
    #[test]
    fn configs_recorded_before_the_newer_keys_load_with_the_settings_of_their_time() {
        let cfg = Config::default();
        assert!(
            cfg.sim.settle_dt != cfg.sim.dt
                && cfg.sim.relax_iterations != 0
                && cfg.sim.layer_grid_interval != 1
                && cfg.sim.settle_relaxation != cfg.sim.relaxation
        );
        assert!(cfg.sim.later_push_dt != cfg.sim.dt && cfg.sim.later_push_iterations != cfg.sim.iterations);
        let mut old = serde_json::to_value(&cfg).unwrap();
        let map = old.as_object_mut().unwrap();
        map.remove("settle_dt");
        map.remove("relax_iterations");
        map.remove("layer_grid_interval");
        map.remove("settle_relaxation");
        map.remove("later_push_dt");
        map.remove("later_push_iterations");
        let back = Config::from_json(&old).unwrap();
        assert_eq!((back.sim.settle_dt, back.sim.relax_iterations, back.sim.layer_grid_interval), (cfg.sim.dt, 0, 1));
        assert_eq!(back.sim.settle_relaxation, cfg.sim.relaxation);
        assert_eq!(
            (back.sim.later_push_dt, back.sim.later_push_iterations),
            (cfg.sim.dt, cfg.sim.iterations),
            "every push ran alike"
        );
    }

    #[test]
    fn unknown_keys_are_refused_in_every_table() {
        for bad in [
            "stifness = 1.0",
            "[material]\nstifness = 1.0",
            "[render]\nsise = 3",
            "[render.camera]\nzoom = 2.0",
            "[randomize]\ntilt = 3",
        ] {
            let err = Config::from_toml(bad, "t").unwrap_err().to_string();
            assert!(err.contains("unknown field"), "{bad}: {err}");
        }
        assert!(Config::from_toml("[render]\nsize = 3", "t").is_err(), "out of range");
        let e = Config::from_toml("preset = \"fancy\"", "t").unwrap_err().to_string();
        assert!(e.contains("preset") && e.contains("fancy"), "{e}");
        for bad in ["pushes = 0", "pushes = 5", "pushes = -1", "pushes = 1.5"] {
            let e = Config::from_toml(bad, "t").unwrap_err().to_string();
            assert!(e.contains("pushes"), "{bad}: {e}");
        }
        assert_eq!(Config::from_toml("pushes = 3", "t").unwrap().pushes, 3);
        let e = Config::from_toml("preset = \"random\"\n[randomize]\ncamera_height = [0.6, 0.4]", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("randomize.camera_height"), "{e}");
    }
}
