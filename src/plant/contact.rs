//! Rapier worlds with contacts, made for rollouts: many replicas in one world that never
//! touch each other, and steps that remember nothing of earlier steps.
//!
//! A rollout restores a replica to the true plant's state and steps it; its path must not
//! depend on what the world simulated before (another rollout, the last control step's). Rapier
//! and parry carry three memories between steps: the contact impulses a step warm-starts from,
//! recycled contact points, and each pair's contact manifold (parry keeps a manifold while the
//! shapes barely move, and starts its GJK search from the last normal). The first two are
//! settings ([`contact_parameters`]); the third is cleared by the narrow phase's query
//! dispatcher ([`Memoryless`]) before each pair's contacts are computed.

use rapier3d::parry::query::{
    ClosestPoints, Contact, ContactManifold, ContactManifoldsWorkspace, DefaultQueryDispatcher,
    NonlinearRigidMotion, PersistentQueryDispatcher, QueryDispatcher, ShapeCastHit,
    ShapeCastOptions, Unsupported,
};
use rapier3d::parry::shape::Shape;
use rapier3d::prelude::*;

/// Replicas whose collision groups differ never meet in the broad phase's pair filter; 32
/// groups exist, so replicas 32 apart share one and the contact filter separates them.
pub(super) fn replica_groups(replica: usize) -> InteractionGroups {
    let bit = Group::from_bits_truncate(1u32 << (replica % 32));
    InteractionGroups::new(bit, bit, InteractionTestMode::And)
}

/// The collision groups of a world where an arm pushes objects: each replica's link colliders
/// meet its objects but not each other (the arm's own contacts are its self-collision test,
/// and its neighbouring links overlap at their joints), and its objects meet its links and
/// each other. 16 pairs of groups exist, so replicas 16 apart share one and the contact filter
/// separates them.
pub(super) fn arm_groups(replica: usize, link: bool) -> InteractionGroups {
    let object = 1u32 << (replica % 16);
    let arm = object << 16;
    let (member, filter) = if link {
        (arm, object)
    } else {
        (object, object | arm)
    };
    InteractionGroups::new(
        Group::from_bits_truncate(member),
        Group::from_bits_truncate(filter),
        InteractionTestMode::And,
    )
}

/// Keeps the replicas of one world apart: a contact is solved only between colliders of the
/// same replica (their `user_data`), and between a support and a free object
/// ([`super::object::Supports`]).
pub struct ReplicaFilter;

impl PhysicsHooks for ReplicaFilter {
    fn filter_contact_pair(&self, context: &PairFilterContext) -> Option<SolverFlags> {
        let tag = |h: ColliderHandle| context.colliders.get(h).map(|c| c.user_data);
        let (a, b) = (tag(context.collider1)?, tag(context.collider2)?);
        super::object::may_touch(a, b).then_some(SolverFlags::COMPUTE_RIGID_IMPULSES)
    }
}

/// Integration settings of a world with contacts: the solver's default iterations, and no
/// memory of earlier steps. Rapier warm-starts a step's contact impulses from the last step's
/// and recycles its contact points; a restored replica would then depend on what its world
/// simulated before, and a rollout would not start where the true plant is.
pub fn contact_parameters(mut base: IntegrationParameters) -> IntegrationParameters {
    let defaults = IntegrationParameters::default();
    base.num_solver_iterations = defaults.num_solver_iterations;
    base.warmstart_coefficient = 0.0;
    base.contact_recycling = false;
    base
}

/// Integration settings of a world where free objects rest on supports under gravity: four
/// projected Gauss-Seidel passes per substep instead of one. A step starts its contact
/// impulses from zero (see [`contact_parameters`]), and one pass leaves a resting body's
/// friction unconverged: a box at rest on a table crept at 4 mm/s and stayed tilted by half a
/// degree, and a cylinder with it; with four each comes to rest, level (tests/free_objects.rs).
pub fn resting_parameters(mut base: IntegrationParameters) -> IntegrationParameters {
    base.num_internal_pgs_iterations = 4;
    base
}

/// The parts of a world as it was built, for worlds that go back to them at the start of
/// every run ([`super::RolloutBatch::begin`]). Where a replica has several contacts at once
/// (an arm's links on an object), Rapier's solver takes them, and the bodies, in orders that
/// follow the world's history (its bounding-volume tree, pair graph and islands, the bodies'
/// pending changes); a restore sets every body where a state says, but not those orders, so
/// a rollout would depend at the f32 rounding level on what its world simulated before, and
/// results on which thread got which world. A world rebuilt for every run gives the same
/// results at any thread count; a copy of the parts does so for a fraction of the cost.
#[derive(Clone)]
pub struct Pristine {
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
}

impl Pristine {
    /// The parts of `world` as they are now.
    pub fn of(world: &PhysicsWorld) -> Self {
        Self {
            islands: world.islands.clone(),
            broad_phase: world.broad_phase.clone(),
            narrow_phase: world.narrow_phase.clone(),
            bodies: world.bodies.clone(),
            colliders: world.colliders.clone(),
            impulse_joints: world.impulse_joints.clone(),
            multibody_joints: world.multibody_joints.clone(),
        }
    }

    /// Puts `world` back to these parts, with a new pipeline (whose buffers the last steps
    /// filled).
    pub fn reset(&self, world: &mut PhysicsWorld) {
        let p = self.clone();
        world.islands = p.islands;
        world.broad_phase = p.broad_phase;
        world.narrow_phase = p.narrow_phase;
        world.bodies = p.bodies;
        world.colliders = p.colliders;
        world.impulse_joints = p.impulse_joints;
        world.multibody_joints = p.multibody_joints;
        world.physics_pipeline = PhysicsPipeline::new();
        world.ccd_solver = CCDSolver::new();
    }
}

/// A narrow phase whose contacts are computed from the shapes' poses alone.
pub fn narrow_phase() -> NarrowPhase {
    NarrowPhase::with_query_dispatcher(Memoryless)
}

/// parry's default dispatcher with every persistent contact computed afresh: each pair's old
/// manifolds and workspace are dropped before its contacts are found.
pub struct Memoryless;

type Manifold = ContactManifold<ContactManifoldData, ContactData>;

impl QueryDispatcher for Memoryless {
    fn intersection_test(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
    ) -> Result<rapier3d::parry::query::ShapeIntersection, Unsupported> {
        DefaultQueryDispatcher.intersection_test(pos12, g1, g2)
    }

    fn distance(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
    ) -> Result<rapier3d::parry::query::ShapeDistance, Unsupported> {
        DefaultQueryDispatcher.distance(pos12, g1, g2)
    }

    fn contact(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        prediction: Real,
    ) -> Result<Option<Contact>, Unsupported> {
        DefaultQueryDispatcher.contact(pos12, g1, g2, prediction)
    }

    fn closest_points(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        max_dist: Real,
    ) -> Result<ClosestPoints, Unsupported> {
        DefaultQueryDispatcher.closest_points(pos12, g1, g2, max_dist)
    }

    fn cast_shapes(
        &self,
        pos12: &Pose,
        local_vel12: Vector,
        g1: &dyn Shape,
        g2: &dyn Shape,
        options: ShapeCastOptions,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        DefaultQueryDispatcher.cast_shapes(pos12, local_vel12, g1, g2, options)
    }

    fn cast_shapes_nonlinear(
        &self,
        motion1: &NonlinearRigidMotion,
        g1: &dyn Shape,
        motion2: &NonlinearRigidMotion,
        g2: &dyn Shape,
        start_time: Real,
        end_time: Real,
        stop_at_penetration: bool,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        DefaultQueryDispatcher.cast_shapes_nonlinear(
            motion1,
            g1,
            motion2,
            g2,
            start_time,
            end_time,
            stop_at_penetration,
        )
    }
}

impl PersistentQueryDispatcher<ContactManifoldData, ContactData> for Memoryless {
    fn contact_manifolds(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        prediction: Real,
        manifolds: &mut Vec<Manifold>,
        workspace: &mut Option<ContactManifoldsWorkspace>,
    ) -> Result<(), Unsupported> {
        manifolds.clear();
        *workspace = None;
        DefaultQueryDispatcher.contact_manifolds(pos12, g1, g2, prediction, manifolds, workspace)
    }

    fn contact_manifold_convex_convex(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        normal_constraints1: Option<&dyn rapier3d::parry::query::details::NormalConstraints>,
        normal_constraints2: Option<&dyn rapier3d::parry::query::details::NormalConstraints>,
        prediction: Real,
        manifold: &mut Manifold,
    ) -> Result<(), Unsupported> {
        *manifold = Manifold::new();
        PersistentQueryDispatcher::<ContactManifoldData, ContactData>::contact_manifold_convex_convex(
            &DefaultQueryDispatcher,
            pos12,
            g1,
            g2,
            normal_constraints1,
            normal_constraints2,
            prediction,
            manifold,
        )
    }
}
