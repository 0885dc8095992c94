// Mirror of src/physics/collision.rs (in progress).
