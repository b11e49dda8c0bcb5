//! The performance profile as a standalone SVG figure.

use super::report::{Curve, Profile};

const COLORS: [&str; 6] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
];

/// The profile as a standalone SVG figure (log2 axis of tau).
pub fn profile_svg(p: &Profile, title: &str) -> String {
    let (w, h) = (720.0, 440.0);
    let (l, r, t, b) = (70.0, 170.0, 40.0, 55.0);
    let (pw, ph) = (w - l - r, h - t - b);
    let xmax_log = (p.max_ratio * 1.25).log2().max(1.0).ceil();
    let x = |tau: f64| l + 4.0 + (pw - 4.0) * (tau.log2() / xmax_log).clamp(0.0, 1.0);
    // a little room above rho = 1 and right of tau = 1 so curves there stay visible
    let y = |rho: f64| t + ph * (1.0 - rho / 1.04);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"13\">\n\
         <rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"24\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
        l + pw / 2.0,
        xml_escape(title)
    );
    // grid and ticks
    for k in 0..=(xmax_log as i32) {
        let tau = 2f64.powi(k);
        let xx = x(tau);
        s += &format!(
            "<line x1=\"{xx:.1}\" y1=\"{t}\" x2=\"{xx:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>\n<text x=\"{xx:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n",
            t + ph,
            t + ph + 18.0,
            tau
        );
    }
    for k in 0..=5 {
        let rho = k as f64 / 5.0;
        let yy = y(rho);
        s += &format!(
            "<line x1=\"{l}\" y1=\"{yy:.1}\" x2=\"{:.1}\" y2=\"{yy:.1}\" stroke=\"#ddd\"/>\n<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{rho:.1}</text>\n",
            l + pw,
            l - 6.0,
            yy + 4.0
        );
    }
    s += &format!(
        "<rect x=\"{l}\" y=\"{t}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>\n\
         <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">tau (ratio to the best backend, log2 scale)</text>\n\
         <text x=\"18\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {:.1})\">share of cases rho(tau)</text>\n",
        l + pw / 2.0,
        h - 12.0,
        t + ph / 2.0,
        t + ph / 2.0
    );
    let xend = l + pw;
    let path = |c: &Curve| {
        let mut d = format!("M {:.1} {:.1}", x(1.0), y(0.0));
        for &(tau, rho) in &c.points {
            d += &format!(" H {:.1} V {:.1}", x(tau), y(rho));
        }
        d + &format!(" H {xend:.1}")
    };
    let mut dotted_any = false;
    for (k, c) in p.curves.iter().enumerate() {
        let col = COLORS[k % COLORS.len()];
        // the third line style: the same backend counting worse optima
        // as solved, drawn only where it differs
        if let Some(w) = p.converged_curves.get(k).filter(|w| w.points != c.points) {
            dotted_any = true;
            s += &format!(
                "<path d=\"{}\" fill=\"none\" stroke=\"{col}\" stroke-width=\"1.6\" stroke-dasharray=\"2 3\"/>\n",
                path(w)
            );
        }
        let dash = if k % 2 == 1 {
            " stroke-dasharray=\"7 4\""
        } else {
            ""
        };
        s += &format!(
            "<path d=\"{}\" fill=\"none\" stroke=\"{col}\" stroke-width=\"2.2\"{dash}/>\n",
            path(c)
        );
        let ly = t + 20.0 + 24.0 * k as f64;
        s += &format!(
            "<line x1=\"{:.1}\" y1=\"{ly:.1}\" x2=\"{:.1}\" y2=\"{ly:.1}\" stroke=\"{col}\" stroke-width=\"2.2\"{dash}/>\n<text x=\"{:.1}\" y=\"{:.1}\">{}</text>\n",
            xend + 15.0,
            xend + 45.0,
            xend + 52.0,
            ly + 4.0,
            xml_escape(&c.backend)
        );
    }
    if dotted_any {
        let ly = t + 20.0 + 24.0 * p.curves.len() as f64;
        s += &format!(
            "<line x1=\"{:.1}\" y1=\"{ly:.1}\" x2=\"{:.1}\" y2=\"{ly:.1}\" stroke=\"#555\" stroke-width=\"1.6\" stroke-dasharray=\"2 3\"/>\n<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\">with worse optima</text>\n",
            xend + 15.0,
            xend + 45.0,
            xend + 52.0,
            ly + 4.0
        );
    }
    let legend_rows = p.curves.len() + dotted_any as usize;
    s += &format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\" fill=\"#555\">{} cases</text>\n</svg>\n",
        xend + 15.0,
        t + 20.0 + 24.0 * legend_rows as f64 + 6.0,
        p.problems
    );
    s
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
