//! Assembling a pipeline's `Schedule` from system functions, stage by stage, recording under
//! the functions' own names what was put in and what was left out (DESIGN 4), and timing each
//! stage.

use std::any::TypeId;
use std::collections::HashSet;
use std::time::Instant;

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{
    ApplyDeferred, LogLevel, ScheduleBuildSettings, ScheduleConfigs, ScheduleLabel,
};
use bevy_ecs::system::ScheduleSystem;
use serde::Serialize;

use crate::stage::StageSystems;

/// A system left out of a schedule, with why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct LeftOut {
    /// The system's stable name ([`system_name`], with its [`Variant`] suffix if any).
    pub system: String,
    /// Why the scene does not need it.
    pub reason: String,
}

/// Work a system in the schedule skips for this scene (a ray kind the tracer does not cast):
/// not a system of its own, so not in `left_out`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct LeftOutPart {
    /// The system in the schedule that skips it.
    pub system: String,
    /// What it skips (named as its count in the report, e.g. `shadow_rays`).
    pub part: String,
    /// Why the scene does not need it.
    pub reason: String,
}

/// The variants of a generic system function that a recipe tells apart by name: the variant's
/// name is the function's name followed by the suffix.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Variant {
    /// `_depth_cued`: the `<true>` instance of a rasterize system generic over depth cueing.
    DepthCued,
}

impl Variant {
    /// The suffix appended to the function's name.
    #[must_use]
    pub fn suffix(self) -> &'static str {
        match self {
            Self::DepthCued => "_depth_cued",
        }
    }
}

/// The stable name of the system function `system`: its own name, without the module path or
/// generic parameters (`foley_engine::shading::phong::rasterize_phong<true>` is
/// `rasterize_phong`).
///
/// It is read off the function's type, the string bevy names a function system by
/// (`DebugName::type_name`); bevy's `System::name` holds it only with bevy's `debug` feature,
/// which this workspace leaves off.
///
/// # Panics
/// If `system` is not a named function (a closure has no stable name).
#[must_use]
pub fn system_name<F>(system: &F) -> &'static str {
    let path = std::any::type_name_of_val(system);
    let path = path.split('<').next().unwrap_or(path);
    let name = path.rsplit("::").next().unwrap_or(path);
    let identifier = name.starts_with(|c: char| c.is_alphabetic() || c == '_')
        && name.chars().all(|c| c.is_alphanumeric() || c == '_');
    assert!(
        identifier,
        "a recipe's systems are named functions (a closure has no stable name): {path}"
    );
    name
}

/// The stable name of `system`, or of its `variant`.
fn step_name<F>(system: &F, variant: Option<Variant>) -> String {
    let name = system_name(system);
    match variant {
        Some(v) => format!("{name}{}", v.suffix()),
        None => name.to_owned(),
    }
}

/// One step of a recipe: a system's stable name and the stage it runs in.
#[derive(Clone, Debug, PartialEq, Eq, Hash, SystemSet)]
pub struct Step(pub String);

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, SystemSet)]
struct StageStart(StageSystems);

/// When each stage of the last run began, and when the run ended.
#[derive(Resource, Clone, Debug, Default)]
pub struct StageClock {
    /// (stage, start) in run order.
    pub marks: Vec<(StageSystems, Instant)>,
    /// End of the last stage.
    pub end: Option<Instant>,
}

impl StageClock {
    /// Seconds per stage of the last run (stages with no systems included, ~0).
    #[must_use]
    pub fn stage_seconds(&self) -> Vec<(StageSystems, f64)> {
        match (self.marks.first(), self.end) {
            (Some(first), Some(end)) => self.stage_seconds_within(first.1, end),
            _ => Vec::new(),
        }
    }

    /// Seconds per stage of the last run, where the run is timed from `start` to `finish` by
    /// its caller: the executor's time before the first stage counts to the first stage and
    /// after the last to the last, so the stages sum to `finish - start` exactly.
    #[must_use]
    pub fn stage_seconds_within(
        &self,
        start: Instant,
        finish: Instant,
    ) -> Vec<(StageSystems, f64)> {
        let n = self.marks.len();
        self.marks
            .iter()
            .enumerate()
            .map(|(i, &(stage, begin))| {
                let from = if i == 0 { start } else { begin };
                let to = if i + 1 == n {
                    finish
                } else {
                    self.marks[i + 1].1
                };
                (stage, to.saturating_duration_since(from).as_secs_f64())
            })
            .collect()
    }
}

/// A pipeline's schedule with the names of the systems in it and of those left out.
pub struct Recipe {
    /// The schedule (run it on the world).
    pub schedule: Schedule,
    /// Systems in the schedule, in the order they were added.
    pub systems: Vec<(StageSystems, String)>,
    /// Systems left out, with reasons.
    pub left_out: Vec<LeftOut>,
    /// Work systems in the schedule skip, with reasons.
    pub left_out_parts: Vec<LeftOutPart>,
    /// The bevy system type of each of `systems`, in the same order (see [`Recipe::validate`]).
    system_types: Vec<TypeId>,
}

impl Recipe {
    /// An empty recipe whose stages run in the chapter's order, each timed.
    #[must_use]
    pub fn new(label: impl ScheduleLabel) -> Self {
        let mut schedule = Schedule::new(label);
        schedule.set_build_settings(ScheduleBuildSettings {
            ambiguity_detection: LogLevel::Error,
            ..Default::default()
        });
        // The stages run strictly in the chapter's order.
        for pair in StageSystems::ORDER.windows(2) {
            schedule.configure_sets(pair[1].after(pair[0]));
        }
        for stage in StageSystems::ORDER {
            let first = stage == StageSystems::TraverseDatabase;
            schedule.add_systems(
                (move |mut clock: ResMut<StageClock>| {
                    if first {
                        clock.marks.clear();
                    }
                    clock.marks.push((stage, Instant::now()));
                })
                .in_set(stage)
                .in_set(StageStart(stage)),
            );
        }
        schedule.add_systems(
            (|mut clock: ResMut<StageClock>| clock.end = Some(Instant::now()))
                .after(StageSystems::Display),
        );
        Self {
            schedule,
            systems: Vec::new(),
            left_out: Vec::new(),
            left_out_parts: Vec::new(),
            system_types: Vec::new(),
        }
    }

    /// Systems of the recipe's own, timing the stages (not steps).
    const CLOCK_SYSTEMS: usize = StageSystems::ORDER.len() + 1;

    /// Adds the system function `system` to `stage` under its [`system_name`], after the
    /// systems added to that stage before it (steps within a stage run in the order they are
    /// added).
    pub fn add<M>(&mut self, stage: StageSystems, system: impl IntoSystem<(), (), M>) -> &mut Self {
        let name = step_name(&system, None);
        self.add_step(stage, name, system, |c| c)
    }

    /// Adds the system function `system` as [`Recipe::add`] does, run only on the runs where
    /// `condition` holds: for a system that only rebuilds a cache and reports nothing per run,
    /// e.g. `resource_changed::<WorldBatch>` (bevy's change detection; a schedule's first run
    /// counts as a change).
    pub fn add_run_if<M, C>(
        &mut self,
        stage: StageSystems,
        system: impl IntoSystem<(), (), M>,
        condition: impl SystemCondition<C>,
    ) -> &mut Self {
        let name = step_name(&system, None);
        self.add_step(stage, name, system, |c| c.run_if(condition))
    }

    /// Adds `variant` of the generic system function `system` (e.g. `rasterize_phong::<true>`
    /// as `rasterize_phong_depth_cued`), as [`Recipe::add`] does.
    pub fn add_variant<M>(
        &mut self,
        stage: StageSystems,
        system: impl IntoSystem<(), (), M>,
        variant: Variant,
    ) -> &mut Self {
        let name = step_name(&system, Some(variant));
        self.add_step(stage, name, system, |c| c)
    }

    fn add_step<M>(
        &mut self,
        stage: StageSystems,
        name: String,
        system: impl IntoSystem<(), (), M>,
        configure: impl FnOnce(ScheduleConfigs<ScheduleSystem>) -> ScheduleConfigs<ScheduleSystem>,
    ) -> &mut Self {
        let system = IntoSystem::into_system(system);
        let system_type = system.system_type();
        let previous = self
            .systems
            .iter()
            .rev()
            .find(|(s, _)| *s == stage)
            .map(|(_, n)| n.clone());
        let configs = configure(
            system
                .in_set(stage)
                .in_set(Step(name.clone()))
                .after(StageStart(stage)),
        );
        match previous {
            // Each step reads what the previous one of its stage wrote.
            Some(prev) => self.schedule.add_systems(configs.after(Step(prev))),
            None => self.schedule.add_systems(configs),
        };
        self.systems.push((stage, name));
        self.system_types.push(system_type);
        self
    }

    /// Records that the system function `system` is not in this schedule, and why.
    pub fn leave_out<M>(
        &mut self,
        system: impl IntoSystem<(), (), M>,
        reason: impl Into<String>,
    ) -> &mut Self {
        let name = step_name(&system, None);
        self.push_left_out(name, reason.into())
    }

    /// Records that `variant` of the system function `system` is not in this schedule, and why.
    pub fn leave_out_variant<M>(
        &mut self,
        system: impl IntoSystem<(), (), M>,
        variant: Variant,
        reason: impl Into<String>,
    ) -> &mut Self {
        let name = step_name(&system, Some(variant));
        self.push_left_out(name, reason.into())
    }

    fn push_left_out(&mut self, system: String, reason: String) -> &mut Self {
        self.left_out.push(LeftOut { system, reason });
        self
    }

    /// Adds the system if `needed`, else records it left out with `reason`.
    pub fn add_if<M>(
        &mut self,
        needed: bool,
        stage: StageSystems,
        system: impl IntoSystem<(), (), M>,
        reason: &str,
    ) -> &mut Self {
        if needed {
            self.add(stage, system)
        } else {
            self.leave_out(system, reason)
        }
    }

    /// Adds the plain variant of a rasterize system generic over depth cueing, or with
    /// `depth_cue` its [`Variant::DepthCued`] one, and records the other left out.
    pub fn add_depth_cued<M1, M2>(
        &mut self,
        depth_cue: bool,
        stage: StageSystems,
        plain: impl IntoSystem<(), (), M1>,
        cued: impl IntoSystem<(), (), M2>,
    ) -> &mut Self {
        if depth_cue {
            self.add_variant(stage, cued, Variant::DepthCued);
            self.leave_out(
                plain,
                "the scene has a depth cue: the depth-cued variant runs",
            )
        } else {
            self.add(stage, plain);
            self.leave_out_variant(cued, Variant::DepthCued, "no depth_cue in the scene")
        }
    }

    /// Records that the system function `system`, already added, skips `part` for this
    /// scene, and why.
    ///
    /// # Panics
    /// If `system` is not in the recipe: only work of a scheduled system can be skipped.
    pub fn leave_out_part<M>(
        &mut self,
        system: impl IntoSystem<(), (), M>,
        part: &str,
        reason: impl Into<String>,
    ) -> &mut Self {
        let name = step_name(&system, None);
        assert!(
            self.systems.iter().any(|(_, n)| *n == name),
            "{name} skips {part}, but is not in the recipe"
        );
        self.left_out_parts.push(LeftOutPart {
            system: name,
            part: part.to_owned(),
            reason: reason.into(),
        });
        self
    }

    /// Names of the systems in the schedule, in stage order.
    #[must_use]
    pub fn system_names(&self) -> Vec<String> {
        let mut v = self.systems.clone();
        v.sort_by_key(|(s, _)| *s);
        v.into_iter().map(|(_, n)| n).collect()
    }

    /// Checks that what the recipe reports is what its schedule holds: `systems` are exactly
    /// the schedule's systems besides the stage clock and bevy's sync points, named once each; no system is both in
    /// and left out; every skipped part belongs to a system in the schedule. Call it after
    /// the schedule is initialised (run, or `schedule.initialize`).
    ///
    /// # Errors
    /// The first claim that is not true, in words.
    pub fn validate(&self) -> Result<(), String> {
        let scheduled: Vec<TypeId> = self
            .schedule
            .systems()
            .map_err(|_| "the schedule is not initialised".to_owned())?
            .map(|(_, system)| system.system_type())
            // The sync points bevy inserts to apply commands are not steps.
            .filter(|ty| *ty != TypeId::of::<ApplyDeferred>())
            .collect();
        if scheduled.len() != self.systems.len() + Self::CLOCK_SYSTEMS {
            return Err(format!(
                "the schedule holds {} systems besides the stage clock, the recipe names {}",
                scheduled.len().saturating_sub(Self::CLOCK_SYSTEMS),
                self.systems.len()
            ));
        }
        for ((_, name), ty) in self.systems.iter().zip(&self.system_types) {
            if !scheduled.contains(ty) {
                return Err(format!("{name} is reported but not in the schedule"));
            }
        }
        let mut names = HashSet::new();
        for (_, name) in &self.systems {
            if !names.insert(name.as_str()) {
                return Err(format!("{name} is in the schedule twice"));
            }
        }
        let mut left = HashSet::new();
        for l in &self.left_out {
            if names.contains(l.system.as_str()) {
                return Err(format!("{} is both in the schedule and left out", l.system));
            }
            if !left.insert(l.system.as_str()) {
                return Err(format!("{} is left out twice", l.system));
            }
        }
        for p in &self.left_out_parts {
            if !names.contains(p.system.as_str()) {
                return Err(format!(
                    "{} skips {} but is not scheduled",
                    p.system, p.part
                ));
            }
        }
        Ok(())
    }

    /// Runs the schedule once on `world` (inserting the stage clock if absent).
    pub fn run(&mut self, world: &mut World) {
        if !world.contains_resource::<StageClock>() {
            world.insert_resource(StageClock::default());
        }
        self.schedule.run(world);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
    struct TestSchedule;

    #[derive(Resource, Default)]
    struct Log(Vec<&'static str>);

    fn display(mut l: ResMut<Log>) {
        l.0.push("display");
    }
    fn clip_first(mut l: ResMut<Log>) {
        l.0.push("clip_first");
    }
    fn clip_second(mut l: ResMut<Log>) {
        l.0.push("clip_second");
    }
    fn traverse<const CUED: bool>(mut l: ResMut<Log>) {
        l.0.push(if CUED {
            "traverse_depth_cued"
        } else {
            "traverse"
        });
    }
    fn unused(_: ResMut<Log>) {}

    fn recipe() -> Recipe {
        let mut recipe = Recipe::new(TestSchedule);
        recipe.add(StageSystems::Display, display);
        recipe.add(StageSystems::Clip, clip_first);
        recipe.add(StageSystems::Clip, clip_second);
        recipe.add_depth_cued(
            true,
            StageSystems::TraverseDatabase,
            traverse::<false>,
            traverse::<true>,
        );
        recipe.leave_out(unused, "not needed");
        recipe
    }

    #[test]
    fn steps_run_in_stage_then_add_order_without_ambiguity() {
        let mut world = World::new();
        world.init_resource::<Log>();
        let mut recipe = recipe();
        recipe
            .schedule
            .initialize(&mut world)
            .expect("no ambiguities");
        assert_eq!(recipe.validate(), Ok(()));
        recipe.run(&mut world);
        let order = [
            "traverse_depth_cued",
            "clip_first",
            "clip_second",
            "display",
        ];
        assert_eq!(world.resource::<Log>().0, order);
        assert_eq!(recipe.system_names(), order);
        let left: Vec<_> = recipe.left_out.iter().map(|l| l.system.as_str()).collect();
        assert_eq!(left, ["traverse", "unused"]);
        let clock = world.resource::<StageClock>();
        assert_eq!(clock.stage_seconds().len(), StageSystems::ORDER.len());
    }

    #[derive(Resource, Default)]
    struct Source(u32);

    fn rebuild(mut l: ResMut<Log>) {
        l.0.push("rebuild");
    }

    #[test]
    fn a_run_condition_step_runs_only_when_its_input_changed() {
        let mut world = World::new();
        world.init_resource::<Log>();
        world.init_resource::<Source>();
        let mut recipe = Recipe::new(TestSchedule);
        recipe.add_run_if(
            StageSystems::ModelingTransform,
            rebuild,
            resource_changed::<Source>,
        );
        recipe.schedule.initialize(&mut world).expect("builds");
        // The condition is not a step: the recipe still names exactly the schedule's systems.
        assert_eq!(recipe.validate(), Ok(()));
        let runs = |world: &World| world.resource::<Log>().0.len();
        recipe.run(&mut world);
        assert_eq!(runs(&world), 1, "the first run counts as a change");
        recipe.run(&mut world);
        assert_eq!(runs(&world), 1, "ran with its input unchanged");
        world.resource_mut::<Source>().0 += 1;
        recipe.run(&mut world);
        assert_eq!(runs(&world), 2, "did not run after its input changed");
    }

    #[test]
    fn names_are_the_functions_without_path_or_generics() {
        assert_eq!(system_name(&traverse::<true>), "traverse");
        assert_eq!(system_name(&clip_first), "clip_first");
    }

    #[test]
    #[should_panic(expected = "named functions")]
    fn a_closure_has_no_name() {
        let _ = system_name(&|_: ResMut<Log>| {});
    }

    #[test]
    fn validate_catches_a_system_both_in_and_left_out() {
        let mut world = World::new();
        let mut recipe = recipe();
        recipe.leave_out(display, "contradiction");
        recipe.schedule.initialize(&mut world).expect("builds");
        assert!(recipe.validate().unwrap_err().contains("display"));
    }

    #[test]
    fn validate_catches_a_system_scheduled_behind_the_recipe_s_back() {
        let mut world = World::new();
        let mut recipe = recipe();
        recipe
            .schedule
            .add_systems(unused.after(StageSystems::Display));
        recipe.schedule.initialize(&mut world).expect("builds");
        assert!(recipe.validate().is_err());
    }

    #[test]
    #[should_panic(expected = "not in the recipe")]
    fn only_a_scheduled_system_skips_a_part() {
        recipe().leave_out_part(unused, "rays", "none");
    }
}
