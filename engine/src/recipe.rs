//! Assembling a pipeline's `Schedule` from named systems, stage by stage, recording what was put
//! in and what was left out (DESIGN 4), and timing each stage.

use std::time::Instant;

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{LogLevel, ScheduleBuildSettings, ScheduleLabel};
use bevy_ecs::system::ScheduleSystem;
use serde::Serialize;

use crate::stage::StageSystems;

/// A system left out of a schedule, with why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct LeftOut {
    /// The system's (function) name.
    pub system: String,
    /// Why the scene does not need it.
    pub reason: String,
}

/// One step of a recipe: a system's stable name and the stage it runs in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, SystemSet)]
pub struct Step(pub &'static str);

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
    /// Systems in the schedule, in stage order.
    pub systems: Vec<(StageSystems, &'static str)>,
    /// Systems left out, with reasons.
    pub left_out: Vec<LeftOut>,
    last_in_stage: Vec<(StageSystems, &'static str)>,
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
            last_in_stage: Vec::new(),
        }
    }

    /// Adds `system` under its stable `name` to `stage`, after the systems added to that stage
    /// before it (steps within a stage run in the order they are added).
    pub fn add<M>(
        &mut self,
        stage: StageSystems,
        name: &'static str,
        system: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        let previous = self
            .last_in_stage
            .iter()
            .rev()
            .find(|(s, _)| *s == stage)
            .map(|(_, n)| *n);
        let configs = system
            .in_set(stage)
            .in_set(Step(name))
            .after(StageStart(stage));
        match previous {
            // Each step reads what the previous one of its stage wrote.
            Some(prev) => self.schedule.add_systems(configs.after(Step(prev))),
            None => self.schedule.add_systems(configs),
        };
        self.systems.push((stage, name));
        self.last_in_stage.push((stage, name));
        self
    }

    /// Records that `name` is not in this schedule, and why.
    pub fn leave_out(&mut self, name: &str, reason: impl Into<String>) -> &mut Self {
        self.left_out.push(LeftOut {
            system: name.to_owned(),
            reason: reason.into(),
        });
        self
    }

    /// Adds the system if `needed`, else records it left out with `reason`.
    pub fn add_if<M>(
        &mut self,
        needed: bool,
        stage: StageSystems,
        name: &'static str,
        system: impl IntoScheduleConfigs<ScheduleSystem, M>,
        reason: &str,
    ) -> &mut Self {
        if needed {
            self.add(stage, name, system)
        } else {
            self.leave_out(name, reason)
        }
    }

    /// Names of the systems in the schedule.
    #[must_use]
    pub fn system_names(&self) -> Vec<String> {
        let mut v = self.systems.clone();
        v.sort_by_key(|(s, _)| *s);
        v.into_iter().map(|(_, n)| n.to_owned()).collect()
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

    #[test]
    fn steps_run_in_stage_then_add_order_without_ambiguity() {
        let mut world = World::new();
        world.init_resource::<Log>();
        let mut recipe = Recipe::new(TestSchedule);
        recipe.add(StageSystems::Display, "d", |mut l: ResMut<Log>| {
            l.0.push("d")
        });
        recipe.add(StageSystems::Clip, "c1", |mut l: ResMut<Log>| {
            l.0.push("c1")
        });
        recipe.add(StageSystems::Clip, "c2", |mut l: ResMut<Log>| {
            l.0.push("c2")
        });
        recipe.add(StageSystems::TraverseDatabase, "t", |mut l: ResMut<Log>| {
            l.0.push("t")
        });
        recipe.leave_out("x", "not needed");
        recipe
            .schedule
            .initialize(&mut world)
            .expect("no ambiguities");
        recipe.run(&mut world);
        assert_eq!(world.resource::<Log>().0, vec!["t", "c1", "c2", "d"]);
        assert_eq!(recipe.system_names(), vec!["t", "c1", "c2", "d"]);
        let clock = world.resource::<StageClock>();
        assert_eq!(clock.stage_seconds().len(), StageSystems::ORDER.len());
    }
}
