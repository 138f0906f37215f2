#!/usr/bin/env python3
"""Writes bpe_reference_vectors.json: random texts and their GPT-2 token ids.

The ids come from a plain Python implementation of docs/design/gpt2.md §4.6 (the `regex` module
for the pre-tokeniser pattern, then rank-ordered merges), reading model/assets/gpt2. Seeded, so the
file is reproducible: python3 tests/model/bpe_reference_vectors_gen.py > tests/model/bpe_reference_vectors.json
"""
import json
import os
import random

import regex

HERE = os.path.dirname(os.path.abspath(__file__))
ASSETS = os.path.join(HERE, "..", "..", "model", "assets", "gpt2")
PATTERN = regex.compile(r"""'s|'t|'re|'ve|'m|'ll|'d| ?\p{L}+| ?\p{N}+| ?[^\s\p{L}\p{N}]+|\s+(?!\S)|\s+""")


def byte_alphabet():
    keep = list(range(33, 127)) + list(range(161, 173)) + list(range(174, 256))
    table, extra = {}, 256
    for b in range(256):
        if b in keep:
            table[b] = chr(b)
        else:
            table[b] = chr(extra)
            extra += 1
    return table


def main():
    with open(os.path.join(ASSETS, "encoder.json"), encoding="utf-8") as f:
        vocab = json.load(f)
    with open(os.path.join(ASSETS, "vocab.bpe"), encoding="utf-8") as f:
        lines = f.read().split("\n")[1:]
    ranks = {}
    for r, line in enumerate(l for l in lines if l):
        a, b = line.split(" ")
        ranks.setdefault((a, b), r)
    b2u = byte_alphabet()

    def bpe(symbols):
        while len(symbols) > 1:
            pairs = [(ranks.get((x, y), None), x, y) for x, y in zip(symbols, symbols[1:])]
            ranked = [p for p in pairs if p[0] is not None]
            if not ranked:
                break
            _, x, y = min(ranked)
            merged, k = [], 0
            while k < len(symbols):
                if k + 1 < len(symbols) and symbols[k] == x and symbols[k + 1] == y:
                    merged.append(x + y)
                    k += 2
                else:
                    merged.append(symbols[k])
                    k += 1
            symbols = merged
        return symbols

    def encode(text):
        ids = []
        for piece in PATTERN.findall(text):
            ids += [vocab[s] for s in bpe([b2u[b] for b in piece.encode("utf-8")])]
        return ids

    rng = random.Random(20261212)
    words = ["the", "The", "red", "ball", "image", "don't", "it's", "I'm", "we'll", "they've",
             "you're", "he'd", "café", "naïve", "Ünïcödé", "東京", "日本語", "Привет", "مرحبا",
             "नमस्ते", "😀", "👍🏽", "1234567", "3.14159", "½", "Ⅻ", "²", "x²", "---", "!!",
             "?!", "...", "'", "''", "'S", "'LL", "(", ")", "[start]", "|image|", "#", "@home",
             "e-mail", "C++20", "0x1F", "tab\there", "ﬁ", "Ⓐ", "𝔘𝔫𝔦"]
    spaces = [" ", "  ", "   ", "\n", "\n\n", "\t", " \n", "\r\n", "\u00a0", "\u3000",
              "\u2003", "\u0085", " \u00a0 "]
    cases = []
    for _ in range(400):
        parts = []
        for _ in range(rng.randint(1, 8)):
            parts.append(rng.choice(words) if rng.random() < 0.7 else rng.choice(spaces))
        text = "".join(parts)
        cases.append({"text": text, "ids": encode(text)})
    print(json.dumps(cases, ensure_ascii=False, indent=0))


if __name__ == "__main__":
    main()
