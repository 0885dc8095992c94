// Mirror of src/physics/integration.rs: the Cholesky solve of the implicit velocity step, the joint rows
// by projected Gauss-Seidel, the position update. Matrices are `MAX_DOFS x MAX_DOFS`, row stride STRIDE.

fn cholesky_in_place(n: u32) -> bool {
    for (var j = 0u; j < n; j++) {
        var d = sys_a[j * STRIDE + j];
        for (var k = 0u; k < j; k++) {
            d -= sys_a[j * STRIDE + k] * sys_a[j * STRIDE + k];
        }
        if (!(d > 0.0)) {
            return false;
        }
        d = sqrt(d);
        sys_a[j * STRIDE + j] = d;
        let inv = 1.0 / d;
        for (var i = j + 1u; i < n; i++) {
            var v = sys_a[i * STRIDE + j];
            for (var k = 0u; k < j; k++) {
                v -= sys_a[i * STRIDE + k] * sys_a[j * STRIDE + k];
            }
            sys_a[i * STRIDE + j] = v * inv;
        }
    }
    return true;
}

fn cholesky_solve(n: u32, b: ptr<function, array<f32, MAX_DOFS>>) {
    for (var i = 0u; i < n; i++) {
        var v = (*b)[i];
        for (var k = 0u; k < i; k++) {
            v -= sys_a[i * STRIDE + k] * (*b)[k];
        }
        (*b)[i] = v / sys_a[i * STRIDE + i];
    }
    for (var k2 = 0u; k2 < n; k2++) {
        let i = n - 1u - k2;
        var v = (*b)[i];
        for (var k = i + 1u; k < n; k++) {
            v -= sys_a[k * STRIDE + i] * (*b)[k];
        }
        (*b)[i] = v / sys_a[i * STRIDE + i];
    }
}

fn solve_velocity(n: u32) -> bool {
    if (!cholesky_in_place(n)) {
        return false;
    }
    var b = rhs;
    cholesky_solve(n, &b);
    rhs = b;
    return true;
}

fn project_joint_rows(n: u32, nrows: u32) {
    if (nrows == 0u) {
        return;
    }
    var cols: array<array<f32, MAX_DOFS>, MAX_ROWS>;
    var impulse: array<f32, MAX_ROWS>;
    for (var r = 0u; r < nrows; r++) {
        var c: array<f32, MAX_DOFS>;
        c[rows[r].dof] = 1.0;
        cholesky_solve(n, &c);
        cols[r] = c;
        impulse[r] = 0.0;
    }
    for (var it = 0u; it < JOINT_ITERATIONS; it++) {
        for (var r = 0u; r < nrows; r++) {
            let row = rows[r];
            let w = cols[r][row.dof];
            let next = min(max(impulse[r] + (row.target_velocity - qd_new[row.dof]) / w, row.lo), row.hi);
            let delta = next - impulse[r];
            impulse[r] = next;
            if (delta != 0.0) {
                for (var d = 0u; d < n; d++) {
                    qd_new[d] += cols[r][d] * delta;
                }
            }
        }
    }
}

fn integrate_positions(n: u32, h: f32) {
    for (var d = 0u; d < n; d++) {
        q[d] += h * qd_new[d];
    }
}
