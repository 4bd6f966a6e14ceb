//! The matrix products of one evaluation step, counted from the networks' sizes: what the
//! inference benchmark divides by a batch's time (achieved GFLOP/s) and times one by one on their
//! own (the machine's attainable rate for the same shapes). Elementwise work (layer norms,
//! softmax, activations) is left out: it is a few percent of the products' FLOPs here.

use super::{PolicyDims, WaypointNetDims};

/// `count` independent products of an `[m, k]` by a `[k, n]` matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MatMul {
    /// Rows of the left operand.
    pub m: usize,
    /// The shared dimension.
    pub k: usize,
    /// Columns of the right operand.
    pub n: usize,
    /// How many of them (a batched product's batch).
    pub count: usize,
}

impl MatMul {
    /// Floating-point operations: a multiply and an add per term.
    pub fn flops(&self) -> f64 {
        2.0 * (self.m * self.k * self.n * self.count) as f64
    }
}

/// The FLOPs of `products`.
pub fn flops(products: &[MatMul]) -> f64 {
    products.iter().map(MatMul::flops).sum()
}

fn linear(rows: usize, inputs: usize, outputs: usize) -> MatMul {
    MatMul {
        m: rows,
        k: inputs,
        n: outputs,
        count: 1,
    }
}

impl PolicyDims {
    /// The products of `Policy::forward_last` over `batch` contexts of `steps` steps: the
    /// embedding and every block but the last over all tokens, the last block's keys and values
    /// over all tokens but its query, attention and MLP on the newest token only, and the head
    /// on that token.
    pub fn forward_last_matmuls(&self, batch: usize, steps: usize) -> Vec<MatMul> {
        let c = self.embed;
        let per_step = if self.action_tokens { 2 } else { 1 };
        let tokens = steps * per_step;
        let rows = batch * tokens;
        let head_dim = c / self.heads.max(1);
        let attention = |queries: usize| {
            [
                MatMul {
                    m: queries,
                    k: head_dim,
                    n: tokens,
                    count: batch * self.heads,
                },
                MatMul {
                    m: queries,
                    k: tokens,
                    n: head_dim,
                    count: batch * self.heads,
                },
            ]
        };
        let mut out = vec![linear(
            batch * steps,
            self.obs_dim + self.target_dim + self.waypoint_dim,
            c,
        )];
        if self.action_tokens {
            out.push(linear(batch * steps, self.act_dim, c));
        }
        for _ in 1..self.layers {
            out.extend([linear(rows, c, c); 3]); // query, key, value
            out.extend(attention(tokens));
            out.extend([
                linear(rows, c, c),
                linear(rows, c, 4 * c),
                linear(rows, 4 * c, c),
            ]);
        }
        out.extend([linear(rows, c, c); 2]); // the last block's keys and values
        out.push(linear(batch, c, c)); // its query
        out.extend(attention(1));
        out.extend([
            linear(batch, c, c),
            linear(batch, c, 4 * c),
            linear(batch, 4 * c, c),
        ]);
        let [h1, h2] = self.head;
        out.extend([
            linear(batch, c, h1),
            linear(batch, h1, h2),
            linear(batch, h2, self.act_dim),
        ]);
        out
    }
}

impl WaypointNetDims {
    /// The products of one forward over `batch` states.
    pub fn forward_matmuls(&self, batch: usize) -> Vec<MatMul> {
        let mut out = vec![linear(batch, self.obs_dim + self.target_dim, self.hidden)];
        out.extend((1..self.layers).map(|_| linear(batch, self.hidden, self.hidden)));
        out.push(linear(batch, self.hidden, self.out_dim));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_policy_at_a_full_context_counts_its_products() {
        let dims = PolicyDims {
            obs_dim: 29,
            target_dim: 2,
            waypoint_dim: 2,
            act_dim: 8,
            context: 20,
            embed: 128,
            layers: 2,
            heads: 16,
            head: [512, 1024],
            action_tokens: false,
        };
        let one = flops(&dims.forward_last_matmuls(1, 20));
        // embed 2*20*33*128; block 1: 20 tokens x (12 C^2 MACs) + attention 2 x 20 x 20 x 128;
        // last block: K, V over 20 tokens, Q, attention of one query, proj and MLP on one token;
        // head 128*512 + 512*1024 + 1024*8.
        let c = 128.0;
        let expected = 2.0
            * (20.0 * 33.0 * c
                + 20.0 * 12.0 * c * c
                + 2.0 * 20.0 * 20.0 * c
                + 2.0 * 20.0 * c * c
                + c * c
                + 2.0 * 20.0 * c
                + 9.0 * c * c
                + c * 512.0
                + 512.0 * 1024.0
                + 1024.0 * 8.0);
        assert_eq!(one, expected);
        assert_eq!(flops(&dims.forward_last_matmuls(32, 20)), 32.0 * one);
        let waypoint = WaypointNetDims {
            obs_dim: 29,
            target_dim: 2,
            out_dim: 2,
            hidden: 1024,
            layers: 4,
            residual: super::super::Residual::StatePrefix,
        };
        let w = flops(&waypoint.forward_matmuls(1));
        assert_eq!(
            w,
            2.0 * (31.0 * 1024.0 + 3.0 * 1024.0 * 1024.0 + 1024.0 * 2.0)
        );
    }
}
