//! Integer expressions, of the weights schema files and of the shader preprocessor's `#if`,
//! `#let` and `$(..)` (so neither `io` nor `gpu` reaches into the other): `2+down_t`, `fc_rate*embed_dim`, `x/2`,
//! `embed_dim % n_head == 0`, `pow(dilation_growth_rate, depth - 1) <= 4096`. Checked
//! arithmetic (a forged size is an error, never an overflow); `/` must divide exactly (a shape
//! that is not a multiple is a mismatch, not a rounding).

use std::collections::BTreeMap;

/// Symbol values an expression may refer to.
pub type Vars = BTreeMap<String, usize>;

/// Evaluates `src`; `Err` names the problem (unknown symbol, overflow, inexact division...).
pub fn eval(src: &str, vars: &Vars) -> Result<i64, String> {
    let toks = lex(src)?;
    let mut p = Parser { toks: &toks, pos: 0, vars, src };
    let v = p.sum()?;
    if p.pos != toks.len() {
        return Err(format!("trailing input in expression `{src}`"));
    }
    Ok(v)
}

/// Evaluates `src` to a non-negative size.
pub fn eval_usize(src: &str, vars: &Vars) -> Result<usize, String> {
    let v = eval(src, vars)?;
    usize::try_from(v).map_err(|_| format!("`{src}` is negative ({v})"))
}

/// Evaluates a constraint `lhs OP rhs` with OP one of `== != >= <= > <`.
pub fn check(src: &str, vars: &Vars) -> Result<bool, String> {
    for op in ["==", "!=", ">=", "<=", ">", "<"] {
        if let Some((l, r)) = src.split_once(op) {
            let (l, r) = (eval(l, vars)?, eval(r, vars)?);
            return Ok(match op {
                "==" => l == r,
                "!=" => l != r,
                ">=" => l >= r,
                "<=" => l <= r,
                ">" => l > r,
                _ => l < r,
            });
        }
    }
    Err(format!("constraint `{src}` has no comparison"))
}

/// The symbols an expression or constraint refers to, in order of first use (function names
/// excluded).
pub fn symbols(src: &str) -> Vec<String> {
    // Comparison operators are not expression tokens; only the names matter here.
    let names: String = src.chars().map(|c| if "<>=!".contains(c) { ' ' } else { c }).collect();
    let toks = lex(&names).unwrap_or_default();
    let mut out: Vec<String> = Vec::new();
    for (i, t) in toks.iter().enumerate() {
        if let Tok::Ident(name) = t {
            let call = toks.get(i + 1) == Some(&Tok::Op('('));
            if !call && !out.contains(name) {
                out.push(name.clone());
            }
        }
    }
    out
}

/// Replaces every `{expr}` in a key template by its value.
pub fn expand(template: &str, vars: &Vars) -> Result<String, String> {
    let mut out = String::with_capacity(template.len());
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close =
            rest[open..].find('}').ok_or_else(|| format!("unclosed `{{` in `{template}`"))? + open;
        out.push_str(&eval(&rest[open + 1..close], vars)?.to_string());
        rest = &rest[close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// Parses a range `a..b` (half-open) into its bounds.
pub fn range(src: &str, vars: &Vars) -> Result<(usize, usize), String> {
    let (a, b) = src.split_once("..").ok_or_else(|| format!("range `{src}` is not `a..b`"))?;
    Ok((eval_usize(a, vars)?, eval_usize(b, vars)?))
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(i64),
    Ident(String),
    Op(char),
}

fn lex(src: &str) -> Result<Vec<Tok>, String> {
    let mut out = Vec::new();
    let cs: Vec<char> = src.chars().collect();
    let mut i = 0;
    while i < cs.len() {
        let c = cs[i];
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() {
            let s = i;
            while i < cs.len() && cs[i].is_ascii_digit() {
                i += 1;
            }
            let t: String = cs[s..i].iter().collect();
            out.push(Tok::Num(t.parse().map_err(|_| format!("number `{t}` too large"))?));
        } else if c.is_alphabetic() || c == '_' {
            let s = i;
            while i < cs.len() && (cs[i].is_alphanumeric() || cs[i] == '_') {
                i += 1;
            }
            out.push(Tok::Ident(cs[s..i].iter().collect()));
        } else if c == '<' && cs.get(i + 1) == Some(&'<') {
            // `a << b`, at the precedence of `*` (the shader preprocessor's powers of two).
            out.push(Tok::Op('<'));
            i += 2;
        } else if "+-*/%(),".contains(c) {
            out.push(Tok::Op(c));
            i += 1;
        } else {
            return Err(format!("unexpected `{c}` in expression `{src}`"));
        }
    }
    Ok(out)
}

struct Parser<'a> {
    toks: &'a [Tok],
    pos: usize,
    vars: &'a Vars,
    src: &'a str,
}

impl Parser<'_> {
    fn peek_op(&self) -> Option<char> {
        match self.toks.get(self.pos) {
            Some(Tok::Op(c)) => Some(*c),
            _ => None,
        }
    }
    fn sum(&mut self) -> Result<i64, String> {
        let mut v = self.product()?;
        while let Some(op @ ('+' | '-')) = self.peek_op() {
            self.pos += 1;
            let r = self.product()?;
            v = if op == '+' { v.checked_add(r) } else { v.checked_sub(r) }.ok_or("overflow")?;
        }
        Ok(v)
    }
    fn product(&mut self) -> Result<i64, String> {
        let mut v = self.atom()?;
        while let Some(op @ ('*' | '/' | '%' | '<')) = self.peek_op() {
            self.pos += 1;
            let r = self.atom()?;
            v = match op {
                '*' => v.checked_mul(r).ok_or("overflow")?,
                '<' => u32::try_from(r).ok().and_then(|r| v.checked_shl(r)).filter(|s| s >> r == v).ok_or("overflow")?,
                _ if r == 0 => return Err(format!("division by zero in `{}`", self.src)),
                '/' if v % r != 0 => {
                    return Err(format!("{v} is not a multiple of {r} in `{}`", self.src))
                }
                '/' => v / r,
                _ => v % r,
            };
        }
        Ok(v)
    }
    fn atom(&mut self) -> Result<i64, String> {
        let t = self
            .toks
            .get(self.pos)
            .cloned()
            .ok_or_else(|| format!("incomplete expression `{}`", self.src))?;
        self.pos += 1;
        match t {
            Tok::Num(n) => Ok(n),
            // min(a, b), max(a, b), div(a, b) (floor division), pow(a, b).
            Tok::Ident(f) if matches!(f.as_str(), "min" | "max" | "div" | "pow") && self.peek_op() == Some('(') => {
                self.pos += 1;
                let a = self.sum()?;
                if self.peek_op() != Some(',') {
                    return Err(format!("`{f}` takes two arguments in `{}`", self.src));
                }
                self.pos += 1;
                let b = self.sum()?;
                if self.peek_op() != Some(')') {
                    return Err(format!("missing `)` in `{}`", self.src));
                }
                self.pos += 1;
                match f.as_str() {
                    "min" => Ok(a.min(b)),
                    "max" => Ok(a.max(b)),
                    "pow" => u32::try_from(b)
                        .ok()
                        .and_then(|b| a.checked_pow(b))
                        .ok_or_else(|| format!("overflow in `{}`", self.src)),
                    _ if b == 0 => Err(format!("division by zero in `{}`", self.src)),
                    _ => Ok(a.div_euclid(b)),
                }
            }
            Tok::Ident(name) => {
                let v = *self.vars.get(&name).ok_or_else(|| format!("unknown symbol `{name}`"))?;
                i64::try_from(v).map_err(|_| format!("{name} = {v} is too large"))
            }
            Tok::Op('(') => {
                let v = self.sum()?;
                if self.peek_op() != Some(')') {
                    return Err(format!("missing `)` in `{}`", self.src));
                }
                self.pos += 1;
                Ok(v)
            }
            Tok::Op('-') => Ok(-self.atom()?),
            Tok::Op(c) => Err(format!("unexpected `{c}` in `{}`", self.src)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arithmetic() {
        let mut v = Vars::new();
        v.insert("down_t".into(), 2);
        v.insert("w".into(), 512);
        assert_eq!(eval("2+down_t", &v).unwrap(), 4);
        assert_eq!(eval("4*w/2 - (1+1)", &v).unwrap(), 1022);
        assert!(eval("w/3", &v).is_err());
        assert!(eval("nope", &v).is_err());
        assert_eq!(expand("a.{2+down_t}.b.{w}", &v).unwrap(), "a.4.b.512");
        assert!(check("w % 16 == 0", &v).unwrap());
        assert_eq!(range("2..2+down_t", &v).unwrap(), (2, 4));
        assert_eq!(eval("1 << down_t", &v).unwrap(), 4);
        assert_eq!(eval("3 * 1 << 2", &v).unwrap(), 12);
        assert_eq!(eval("max(1, div(8, w)) + min(w, 3)", &v).unwrap(), 4);
        assert_eq!(eval("pow(3, down_t)", &v).unwrap(), 9);
        assert_eq!(eval("pow(w, 0)", &v).unwrap(), 1);
        assert!(eval("pow(4294967295, 3)", &v).is_err());
        assert!(eval("pow(2, 0 - 1)", &v).is_err());
        assert_eq!(symbols("embed_dim / n_head % 4 + pow(w, down_t) == 0"), ["embed_dim", "n_head", "w", "down_t"]);
        assert_eq!(symbols("1 << down_t <= w"), ["down_t", "w"]);
    }
}
